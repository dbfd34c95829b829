"""Two live peers in one asyncio program, on loopback, for about 2 s.

Each `wavepeer.Peer` has its own UDP socket, world and control thread; they handshake
(clock offset, common start), run Experiment I and print a few snapshots of peer 1's
world as a renderer would see them. Run: python examples/asyncio_peer.py
"""

from __future__ import annotations

import argparse
import asyncio
import socket

import wavepeer
from wavepeer.runtime import PeerConfig


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


async def main(duration: float, hz: float) -> None:
    p1, p2 = free_port(), free_port()
    # Two control threads in one process share the GIL: spin_yield lets each release it
    # while spinning (one process per peer, or `wavepeer run`'s single thread, times better).
    common = {"duration_s": duration, "scenario": "cooperative", "reconstruction": "hold",
              "spin_yield": True}
    cfg1 = PeerConfig(peer=1, listen=f"127.0.0.1:{p1}", remotes={2: f"127.0.0.1:{p2}"}, **common)
    cfg2 = PeerConfig(peer=2, listen=f"127.0.0.1:{p2}", remotes={1: f"127.0.0.1:{p1}"}, **common)
    async with wavepeer.Peer(cfg1) as peer1, wavepeer.Peer(cfg2) as peer2:
        async for snap in peer1.snapshots(hz=hz):
            pos = ", ".join(f"{name} {x[0]:+.4f}" for name, x in snap.positions)
            print(f"t={snap.t_s:5.3f} s  step {snap.step:5d}  {pos}")
        s1 = await peer1.wait_closed()
        s2 = await peer2.wait_closed()
    for s in (s1, s2):
        t = s["timing"]["period_error_us"]
        print(f"peer {s['peer']}: {s['steps']} steps, period error p99 {t['p99']} us, "
              f"packets sent {s['packets']['sent']} received {s['packets']['received']}, "
              f"{s['timing']['sched']}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--duration", type=float, default=2.0, help="seconds of live run")
    ap.add_argument("--hz", type=float, default=4.0, help="snapshots per second to print")
    args = ap.parse_args()
    asyncio.run(main(args.duration, args.hz))
