"""What one peer world sends another: wave samples per channel, per axis.

These are the payload of a wave packet; `wavepeer.wire` encodes them with a header.
In batched simulation the per-axis values are numpy arrays (one value per run); in the
real-time path and in single runs they are Python floats.
"""

from __future__ import annotations

from typing import Any, NamedTuple

# Channel ids inside a packet from peer i to peer j.
CH_OBJECT = 0  # object link O_i <-> O_j (sender side: O_i's PD endpoint)
CH_PROXY_OF_SENDER = 1  # proxy link D_i -> RDP_ij (sender side: D_i's device endpoint)
CH_PROXY_OF_RECEIVER = 2  # proxy link D_j -> RDP_ji (sender side: RDP_ji's PD endpoint)


class ChannelSample(NamedTuple):
    """One channel's outgoing wave at a packet step.

    `u` is the wave (sqrt(W)), `U` its integral (sqrt(W)*s) and `E` the cumulative wave
    energy the sender has put into the channel (J, sum of u_out^2/2*dt up to and including
    this step), one entry per axis. `E` lets a receiver bound the energy it releases.
    """

    channel: int
    u: tuple[Any, ...]
    U: tuple[Any, ...]
    E: tuple[Any, ...]


class WaveSample(NamedTuple):
    """Everything peer `sender` sends peer `receiver` at one packet step."""

    sender: int
    receiver: int
    seq: int  # per directed pair, 0, 1, 2, ...
    step: int  # the sender's control step index
    channels: tuple[ChannelSample, ...]
