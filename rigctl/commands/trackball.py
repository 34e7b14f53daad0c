"""``rigctl trackball [--port P] [--listen 127.0.0.1:8765]``: steer the rig live from a browser page."""

from __future__ import annotations

import argparse
import signal
import threading

from ._common import add_rig_arguments, check_rate, rig_from


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("trackball", help="serve a page with a quaternion trackball that steers the rig live")
    add_rig_arguments(p)
    p.add_argument("--listen", default="127.0.0.1:8765", metavar="HOST:PORT", help="where to serve (default 127.0.0.1:8765)")
    p.add_argument("--allow-remote", action="store_true", help="allow a non-loopback --listen address")
    p.add_argument("--mode", choices=("shoemake", "bell"), default="shoemake", help="the arcball's sphere (default shoemake)")
    p.add_argument("--no-view", action="store_true", help="do not render the view through the rig's camera")
    p.add_argument("--moves-dir", default=".", metavar="DIR", help="where 'save' writes move files (default .)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ..jobs import open_bus
    from ..trackball_server import TrackballServer, parse_listen

    check_rate(args.rate)
    listen = parse_listen(args.listen, args.allow_remote)
    rig = rig_from(args)
    view = not args.no_view
    if view:
        from ..render import RenderUnavailable, choose_gl

        try:
            choose_gl()  # before the twin imports MuJoCo
        except RenderUnavailable as exc:
            print(f"rigctl trackball: no camera view: {exc.message} ({exc.hint})", flush=True)
            view = False
    with open_bus(rig, args.port) as bus:
        server = TrackballServer(bus, rig, listen, rate=args.rate or 50.0, mode=args.mode, view=view,
                                 allow_remote=args.allow_remote, moves_dir=args.moves_dir)
        done = threading.Event()
        signal.signal(signal.SIGINT, lambda *a: done.set())
        signal.signal(signal.SIGTERM, lambda *a: done.set())
        server.start()
        print(f"rigctl trackball: open {server.url}  (Ctrl-C stops; the head holds)", flush=True)
        done.wait()
        server.stop()
    return 0
