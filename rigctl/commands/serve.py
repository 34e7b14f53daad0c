"""``rigctl serve [--port P] [--rig R] [--rotctld [HOST:]PORT]``: let existing clients drive the rig.

The Hamlib ``rotctld`` front end (gpredict, ``rotctl -m 2``) is in; VISCA-over-IP is still to come.
One process drives one rig; loopback unless ``--allow-remote``; SIGINT or SIGTERM stops motion
(the head holds) and exits 0.
"""

from __future__ import annotations

import argparse
import signal
import threading

from ..errors import RigctlError
from ._common import add_rig_arguments, check_rate, rig_from


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("serve", help="serve the rig to rotctld clients (gpredict, rotctl -m 2)")
    add_rig_arguments(p)
    p.add_argument("--rotctld", metavar="[HOST:]PORT", help="Hamlib rotctld protocol on this TCP address (e.g. 4533)")
    p.add_argument("--azimuth-offset", type=float, default=0.0, metavar="DEG",
                   help="compass bearing the rig faces at pan 0 (default 0: north)")
    p.add_argument("--allow-remote", action="store_true", help="allow a non-loopback listening address")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ..jobs import open_bus
    from ..live import LiveHead
    from ..rotctld import RotctldServer
    from ..trackball_server import parse_listen

    if not args.rotctld:
        raise RigctlError("rigctl serve needs a front end: --rotctld [HOST:]PORT",
                          hint="e.g. rigctl serve --rotctld 4533, then rotctl -m 2 -r 127.0.0.1:4533")
    check_rate(args.rate)
    listen = parse_listen(args.rotctld, args.allow_remote)
    rig = rig_from(args)
    with open_bus(rig, args.port) as bus:
        head = LiveHead(bus, rig, args.rate or 50.0)
        server = RotctldServer(head, listen, azimuth_offset=args.azimuth_offset)
        done = threading.Event()
        signal.signal(signal.SIGINT, lambda *a: done.set())
        signal.signal(signal.SIGTERM, lambda *a: done.set())
        head.start()
        server.start()
        host, port = server.address
        print(f"rigctl serve: rotctld on {host}:{port} for {rig.name}; Ctrl-C stops (the head holds)", flush=True)
        done.wait()
        server.stop()
        head.stop()
    return 0
