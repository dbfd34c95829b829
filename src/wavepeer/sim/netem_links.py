"""The network-emulator model driving the simulator's links on the virtual clock.

Each sent sample is encoded with the real wire format (its size feeds the rate limiter,
and a corrupted copy is a flipped bit in the real bytes, which the receiver's decoder
rejects exactly as the live runtime would). The same seed gives the same decisions as
the relay or the impaired transport on the real clock.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from wavepeer.core.params import ControlParams
from wavepeer.core.samples import WaveSample
from wavepeer.errors import DecodeError
from wavepeer.netem.model import LinkMatrix, NetemModel, flip_bit
from wavepeer.netem.spec import NetemSpec, parse_netem
from wavepeer.sim.links import SimLink, due_step
from wavepeer.wire import WavePacket, decode, encode


class NetemLink:
    """One direction of one peer pair through a `NetemModel`."""

    def __init__(self, model: NetemModel, dt_ns: int, session: int = 0) -> None:
        self.model = model
        self.dt_ns = dt_ns
        self.session = session
        self.sent = 0
        self.corrupt_rejected = 0

    def schedule(self, sample: WaveSample, n: int) -> Iterable[tuple[int, WaveSample]]:
        self.sent += 1
        now_ns = n * self.dt_ns
        data = encode(WavePacket.from_sample(sample, session=self.session, timestamp_ns=now_ns))
        decision = self.model.decide(now_ns, len(data))
        out: list[tuple[int, WaveSample]] = []
        for at_ns, bit in zip(decision.deliver_at_ns, decision.corrupt_bits, strict=True):
            if bit is not None:
                try:
                    packet = decode(flip_bit(data, bit))
                except DecodeError:
                    self.corrupt_rejected += 1
                    continue
                if not isinstance(packet, WavePacket):
                    self.corrupt_rejected += 1
                    continue
                delivered = packet.sample
            else:
                delivered = sample
            out.append((due_step(n, at_ns - now_ns, self.dt_ns), delivered))
        return out


def netem_links(
    control: ControlParams,
    spec: str | NetemSpec | LinkMatrix,
    seed: int = 0,
    overrides: Mapping[tuple[int, int], NetemSpec] | None = None,
) -> dict[tuple[int, int], SimLink]:
    """Links for every ordered peer pair: `spec` (tc-netem text) applies to each direction."""
    if isinstance(spec, LinkMatrix):
        matrix = spec
    else:
        base = parse_netem(spec) if isinstance(spec, str) else spec
        matrix = LinkMatrix(base, overrides or {})
    peers = list(range(1, control.n_peers + 1))
    models = matrix.models(peers, seed)
    return {pair: NetemLink(model, control.dt_ns) for pair, model in models.items()}
