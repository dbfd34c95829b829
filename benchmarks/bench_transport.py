"""Datagrams per second of the UDP transport on asyncio's default loop and on uvloop, beside
a raw blocking socket, measured side by side in one run with 100-byte datagrams.

send: calls of `send()` per second to a sink that is never read (the kernel discards).
recv: datagrams per second handed to `on_datagram` while a separate process floods the port.
Ratios are against the raw socket of the same run; medians of `--repeats`.

    .venv/bin/python benchmarks/bench_transport.py --seconds 2 --repeats 3
"""

from __future__ import annotations

import argparse
import asyncio
import multiprocessing as mp
import socket
import statistics
import time
from collections.abc import Callable

from wavepeer.transport.loop import new_event_loop, uvloop_available
from wavepeer.transport.udp import UdpTransport

PAYLOAD = b"x" * 100


def _flood(port: int, seconds: float, ready: mp.synchronize.Event) -> None:  # type: ignore[name-defined]
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    ready.set()
    end = time.monotonic() + seconds
    dst = ("127.0.0.1", port)
    while time.monotonic() < end:
        for _ in range(256):
            s.sendto(PAYLOAD, dst)
    s.close()


def _with_flood(port: int, seconds: float, measure: Callable[[], float]) -> float:
    ready = mp.Event()
    p = mp.Process(target=_flood, args=(port, seconds + 0.5, ready), daemon=True)
    p.start()
    ready.wait(5)
    try:
        return measure()
    finally:
        p.join(seconds + 5)


def raw_send(seconds: float, sink: tuple[str, int]) -> float:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for _ in range(1000):
            s.sendto(PAYLOAD, sink)
        n += 1000
    rate = n / (time.perf_counter() - t0)
    s.close()
    return rate


def raw_recv(seconds: float) -> float:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(0.2)
    port = s.getsockname()[1]

    def measure() -> float:
        s.recv(2048)  # flood started
        s.settimeout(None)  # plain blocking recv from here: no poll per datagram
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            s.recv(2048)
            n += 1
        return n / (time.perf_counter() - t0)

    try:
        return _with_flood(port, seconds, measure)
    finally:
        s.close()


def transport_send(use_uvloop: bool, seconds: float, sink: tuple[str, int]) -> float:
    async def main() -> float:
        async with UdpTransport() as t:
            n, t0 = 0, time.perf_counter()
            while time.perf_counter() - t0 < seconds:
                for _ in range(1000):
                    t.send(PAYLOAD, sink)
                n += 1000
                await asyncio.sleep(0)  # let the loop breathe, as a real sender would
            return n / (time.perf_counter() - t0)

    loop = new_event_loop(use_uvloop)
    try:
        return loop.run_until_complete(main())
    finally:
        loop.close()


def transport_recv(use_uvloop: bool, seconds: float) -> float:
    async def main() -> float:
        count = [0]
        first = asyncio.get_running_loop().create_future()

        def on(d: bytes, a: tuple[str, int], t: int) -> None:
            count[0] += 1
            if not first.done():
                first.set_result(None)

        t = UdpTransport(recv_buffer=1 << 20)
        t.on_datagram = on
        await t.open()
        port = t.local_address[1]
        loop = asyncio.get_running_loop()
        ready = mp.Event()
        p = mp.Process(target=_flood, args=(port, seconds + 0.5, ready), daemon=True)
        p.start()
        await asyncio.wait_for(first, 10)
        c0, t0 = count[0], time.perf_counter()
        await asyncio.sleep(seconds)
        rate = (count[0] - c0) / (time.perf_counter() - t0)
        t.close()
        await loop.run_in_executor(None, p.join, seconds + 5)
        return rate

    loop = new_event_loop(use_uvloop)
    try:
        return loop.run_until_complete(main())
    finally:
        loop.close()


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--seconds", type=float, default=2.0, help="per measurement")
    ap.add_argument("--repeats", type=int, default=3, help="repeats (medians reported)")
    a = ap.parse_args()
    sink_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink_sock.bind(("127.0.0.1", 0))
    sink = sink_sock.getsockname()
    loops = [("asyncio", False)] + ([("uvloop", True)] if uvloop_available() else [])
    results: dict[str, list[float]] = {}
    for _ in range(a.repeats):
        results.setdefault("raw send", []).append(raw_send(a.seconds, sink))
        results.setdefault("raw recv", []).append(raw_recv(a.seconds))
        for name, flag in loops:
            results.setdefault(f"{name} send", []).append(transport_send(flag, a.seconds, sink))
            results.setdefault(f"{name} recv", []).append(transport_recv(flag, a.seconds))
    sink_sock.close()
    med = {k: statistics.median(v) for k, v in results.items()}
    print(
        f"{'path':<14} {'datagrams/s':>12} {'vs raw':>7}   (100-byte datagrams, median of {a.repeats})"
    )
    for direction in ("send", "recv"):
        raw = med[f"raw {direction}"]
        for name in ["raw", *(n for n, _ in loops)]:
            v = med[f"{name} {direction}"]
            print(f"{name + ' ' + direction:<14} {v:12,.0f} {v / raw:7.2f}")


if __name__ == "__main__":
    main()
