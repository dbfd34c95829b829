"""Network emulation: what a link does to packets (delay, jitter, loss, duplication, corruption, rate).

The pure part lives here: `NetemSpec` (the description, with tc-netem's grammar) and
`NetemModel` (seeded per-packet decisions, time passed in). The asyncio relay that applies
a model to real UDP traffic is `wavepeer.netem.relay`, imported separately so that the
simulator can use the model without pulling in sockets.
"""

from __future__ import annotations

from wavepeer.netem.model import Decision, LinkMatrix, NetemModel, NetemStats, derive_seed, flip_bit
from wavepeer.netem.spec import (
    FourStateLoss,
    GilbertElliott,
    LossModel,
    NetemSpec,
    NoLoss,
    RandomLoss,
    format_netem,
    parse_netem,
    spec_from_options,
)
from wavepeer.netem.units import parse_duration_ns, parse_percent, parse_rate_bps

__all__ = [
    "Decision",
    "FourStateLoss",
    "GilbertElliott",
    "LinkMatrix",
    "LossModel",
    "NetemModel",
    "NetemSpec",
    "NetemStats",
    "NoLoss",
    "RandomLoss",
    "derive_seed",
    "flip_bit",
    "format_netem",
    "parse_duration_ns",
    "parse_netem",
    "parse_percent",
    "parse_rate_bps",
    "spec_from_options",
]
