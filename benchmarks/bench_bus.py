"""The bus: sustained write+read cycles for two servos, against the wire-time ceiling, and host CPU.

Each cycle is what streaming does: one Sync Write of both Goal Positions and one Fast Sync Read of
both Present Positions, through rigctl.bus (the official SDK underneath).  The far end is
``rigctl emulate`` (its own process, a pseudo-terminal) with the timing model on and Return
Delay Time 0, at 1 Mbps and at 4 Mbps.  The ceiling is the wire time of one cycle's bytes
(10 bits a byte): 24 (sync write) + 16 (fast sync read) + 24 (its reply) = 64 bytes.  Targets:
≥ 0.9 of the ceiling, host CPU ≤ 0.5 ms a cycle.  For comparison, the same cycle with the stock
SDK's GroupSyncWrite + GroupSyncRead.fastSyncRead on the stock PortHandler (busy-waiting reads).

Run: python benchmarks/bench_bus.py
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _timing import table  # noqa: E402

import dynamixel_sdk as sdk  # noqa: E402
import numpy as np  # noqa: E402

from rigctl.bus import Bus  # noqa: E402

ROOT = Path(__file__).parents[1]
CYCLE_BYTES = 24 + 16 + 24
N = 2000


def emulator(baud: int):
    proc = subprocess.Popen([sys.executable, "-m", "rigctl", "emulate", "--baud", str(baud), "--return-delay", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, cwd=ROOT)
    return proc, proc.stdout.readline().strip()


def rigctl_cycles(path: str, baud: int) -> tuple[float, float]:
    with Bus(path, baud) as bus:
        ids = [1, 2]
        for sid in ids:
            bus.ping(sid)
            bus.set_return_delay(sid, 0.0)  # as rigctl.stream does before streaming
        goals = np.zeros(2)
        for _ in range(100):
            bus.sync_write_positions(ids, goals)
            bus.sync_read_positions(ids)
        wall0, cpu0 = time.perf_counter(), time.process_time()
        for i in range(N):
            goals[0] = goals[1] = 1e-4 * (i % 100)
            bus.sync_write_positions(ids, goals)
            bus.sync_read_positions(ids)
        wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    return N / wall, cpu / N


def stock_cycles(path: str, baud: int) -> tuple[float, float]:
    port = sdk.PortHandler(path)
    port.openPort()
    port.setBaudRate(baud)
    ph = sdk.PacketHandler(2.0)
    gsw = sdk.GroupSyncWrite(port, ph, 116, 4)
    gsr = sdk.GroupSyncRead(port, ph, 132, 4)
    gsr.addParam(1)
    gsr.addParam(2)
    for sid in (1, 2):
        gsw.addParam(sid, [0, 8, 0, 0])
    for _ in range(100):
        gsw.txPacket()
        gsr.fastSyncRead()
    wall0, cpu0 = time.perf_counter(), time.process_time()
    ok = 0
    for _ in range(N):
        gsw.txPacket()
        ok += gsr.fastSyncRead() == sdk.COMM_SUCCESS
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    port.closePort()
    return N / wall, cpu / N


def main() -> None:
    rows = []
    for baud in (1_000_000, 4_000_000):
        ceiling = baud / (10 * CYCLE_BYTES)
        proc, path = emulator(baud)
        try:
            ours, ours_cpu = rigctl_cycles(path, baud)
            stock, stock_cpu = stock_cycles(path, baud)
        finally:
            proc.terminate()
            proc.wait(10)
        rows.append([f"{baud / 1e6:g} Mbps", f"{ceiling:,.0f}", f"{ours:,.0f}", f"{ours / ceiling:.2f}",
                     f"{ours_cpu * 1e3:.3f}", f"{stock:,.0f}", f"{stock_cpu * 1e3:.3f}", f"{ours / stock:.2f}"])
    print(f"Sync Write + Fast Sync Read of two servos, {N} cycles, twin timing model on (RDT 0)\n")
    print(table(["bus", "ceiling/s", "rigctl.bus/s", "of ceiling (≥ 0.9)", "CPU ms/cycle (≤ 0.5)",
                 "stock SDK/s", "stock CPU ms/cycle", "rigctl ÷ stock"], rows))


if __name__ == "__main__":
    main()
