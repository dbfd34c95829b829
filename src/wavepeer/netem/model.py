"""The network-emulator model: what one direction of one link does to each packet.

Pure and seeded: `NetemModel.decide(now_ns, size)` takes the send time as an argument and
returns when (absolute ns) each copy is delivered, or that the packet is dropped. The
simulator calls it with virtual time, the relay with the real clock; the same seed and the
same calls give the same decisions in both.

Each impairment draws from its own `random.Random` stream, seeded from (seed, name) by
hashing, and every stream advances by the same amount for every packet whatever the other
impairments did. So enabling duplication does not change which packets are lost, and a
lost packet still consumes its delay sample (delays stay aligned with packet numbers).
`random.Random` scalar draws are used because they are several times cheaper per call than
numpy `Generator` scalar draws at the few-kHz packet rates involved.
"""

from __future__ import annotations

import hashlib
import math
import random
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, fields
from functools import lru_cache
from types import MappingProxyType
from typing import Final, NamedTuple

import numpy as np

from wavepeer.errors import NetemSpecError
from wavepeer.netem.spec import (
    Distribution,
    FourStateLoss,
    GilbertElliott,
    LossModel,
    NetemSpec,
    NoLoss,
    RandomLoss,
)

__all__ = [
    "STREAMS",
    "Decision",
    "LinkMatrix",
    "NetemModel",
    "NetemStats",
    "derive_seed",
    "flip_bit",
    "latent_correlation",
    "standard_jitter",
]

STREAMS: Final = ("loss", "delay", "duplicate", "duplicate-delay", "corrupt")
"""Names of the independent random streams of one model (each seeded from (seed, name))."""

_INV_SQRT2: Final = 1.0 / math.sqrt(2.0)
_PARETO_ALPHA: Final = 3.0
_TABLE_MAX: Final = 32767 / 8192  # tc stores standardized values as int16 / NETEM_DIST_SCALE
_TABLE_MIN: Final = -32768 / 8192
_PARETO_CAP_TAIL: Final = (1.5 + 0.75 * _TABLE_MAX) ** -_PARETO_ALPHA  # P(tc's pareto hits the cap)


def derive_seed(seed: int, *labels: object) -> int:
    """A 64-bit seed derived from `seed` and `labels` by hashing: stable across runs and platforms."""
    text = repr((int(seed), *labels)).encode()
    return int.from_bytes(
        hashlib.blake2b(text, digest_size=8, person=b"wavepeer-netem").digest(), "little"
    )


def _stream(seed: int, name: str) -> random.Random:
    return random.Random(derive_seed(seed, "stream", name))


# --------------------------------------------------------------------------- jitter shapes


def standard_jitter(distribution: Distribution, z: float) -> float:
    """Map a standard normal `z` to tc's standardized jitter variate T (delay = mean + jitter*T).

    uniform: T = 2*Phi(z) - 1, uniform on [-1, 1] (tc's default, jitter is the half-width).
    normal: T = z (jitter is the standard deviation).
    pareto: tc's table: T = 4/3 (X - 1.5) with X Pareto(x_m = 1, alpha = 3), capped at 32767/8192.
    paretonormal: tc's table: T = (z + 3*T_pareto)/4 with both taken at the same quantile
    (the normal and pareto quantile functions combined), clipped to the int16 range.
    """
    if distribution == "normal":
        return z
    if distribution == "uniform":
        return math.erf(z * _INV_SQRT2)
    tail = 0.5 * math.erfc(z * _INV_SQRT2)  # 1 - Phi(z), accurate far in the upper tail
    par = (
        _TABLE_MAX
        if tail <= _PARETO_CAP_TAIL
        else (tail ** (-1.0 / _PARETO_ALPHA) - 1.5) * (4.0 / 3.0)
    )
    if distribution == "pareto":
        return par
    return min(_TABLE_MAX, max(_TABLE_MIN, 0.25 * z + 0.75 * par))


@lru_cache(maxsize=8)
def _jitter_table(distribution: Distribution) -> tuple[np.ndarray, np.ndarray]:
    """`standard_jitter` tabulated on a fine z grid, for the correlation calibration only."""
    z = np.linspace(-12.0, 12.0, 24001)
    return z, np.array([standard_jitter(distribution, float(v)) for v in z])


def _standard_jitter_np(distribution: Distribution, z: np.ndarray) -> np.ndarray:
    if distribution == "normal":
        return z
    grid, values = _jitter_table(distribution)
    out: np.ndarray = np.interp(z, grid, values)
    return out


def _output_correlation(distribution: Distribution, rho_z: float) -> float:
    """Pearson correlation of T(Z1), T(Z2) when corr(Z1, Z2) = rho_z (Gauss-Hermite quadrature)."""
    x, w = np.polynomial.hermite_e.hermegauss(120)
    w = w / w.sum()
    t = _standard_jitter_np(distribution, x)
    mean = float(w @ t)
    var = float(w @ (t - mean) ** 2)
    z2 = rho_z * x[:, None] + math.sqrt(max(0.0, 1.0 - rho_z * rho_z)) * x[None, :]
    t2 = _standard_jitter_np(distribution, z2.ravel()).reshape(z2.shape)
    cross = float(w @ ((t[:, None] - mean) * (t2 - mean)) @ w)
    return cross / var


@lru_cache(maxsize=256)
def latent_correlation(distribution: Distribution, rho: float) -> float:
    """The AR(1) coefficient of the latent Gaussian that gives delays a lag-1 correlation `rho`.

    The copula changes correlations a little for non-normal shapes (uniform: rho_out =
    6/pi asin(rho_z/2)), so the latent coefficient is solved for, making the configured
    correlation the one observed in the delays.
    """
    if rho <= 0.0 or rho >= 1.0 or distribution == "normal":
        return min(max(rho, 0.0), 1.0)
    if distribution == "uniform":
        return 2.0 * math.sin(math.pi * rho / 6.0)
    lo, hi = 0.0, 1.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if _output_correlation(distribution, mid) < rho:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _jitter_sampler(spec: NetemSpec, rng: random.Random, correlated: bool) -> Callable[[], float]:
    """A function returning successive jitter offsets in ns (before the clip at zero delay)."""
    jitter = float(spec.jitter_ns)
    dist = spec.distribution
    gauss = rng.gauss
    shape = standard_jitter
    rho = latent_correlation(dist, spec.delay_correlation) if correlated else 0.0
    if rho == 0.0:
        if dist == "uniform":
            rnd = rng.random
            return lambda: jitter * (2.0 * rnd() - 1.0)
        if dist == "normal":
            return lambda: jitter * gauss(0.0, 1.0)
        return lambda: jitter * shape(dist, gauss(0.0, 1.0))
    innov = math.sqrt(1.0 - rho * rho)
    z = gauss(0.0, 1.0)  # start in the stationary law

    def correlated_sample() -> float:
        nonlocal z
        z = rho * z + innov * gauss(0.0, 1.0)
        return jitter * shape(dist, z)

    return correlated_sample


# --------------------------------------------------------------------------- Bernoulli / loss


def _bernoulli(p: float, correlation: float, rng: random.Random) -> Callable[[], bool] | None:
    """Events of probability p with lag-1 correlation `correlation`, rate preserved; None if never."""
    if p <= 0.0:
        return None
    rnd = rng.random
    if correlation <= 0.0:
        return lambda: rnd() < p
    # Markov chain: P(event | previous event) = a + rho, P(event | no event) = a, a = p (1 - rho).
    # Its stationary probability is exactly p and its lag-1 correlation exactly rho.
    after_no = p * (1.0 - correlation)
    after_yes = after_no + correlation
    last = rnd() < p

    def correlated() -> bool:
        nonlocal last
        last = rnd() < (after_yes if last else after_no)
        return last

    return correlated


def _loss_process(loss: LossModel, rng: random.Random) -> Callable[[], bool] | None:
    """A function telling, packet by packet, whether the packet is lost; None for no loss."""
    if isinstance(loss, NoLoss):
        return None
    if isinstance(loss, RandomLoss):
        return _bernoulli(loss.p, loss.correlation, rng)
    rnd = rng.random
    if isinstance(loss, GilbertElliott):
        p, r, loss_bad, loss_good = loss.p, loss.r, loss.one_minus_h, loss.one_minus_k
        bad = False

        def gilbert_elliott() -> bool:
            nonlocal bad
            u_loss = rnd()
            u_move = rnd()  # two draws every packet, whatever the state
            if bad:
                lost = u_loss < loss_bad
                bad = not (u_move < r)
            else:
                lost = u_loss < loss_good
                bad = u_move < p
            return lost

        return gilbert_elliott
    assert isinstance(loss, FourStateLoss)
    p13, p31, p32, p23, p14 = loss.p13, loss.p31, loss.p32, loss.p23, loss.p14
    state = 1

    def four_state() -> bool:
        nonlocal state
        u = rnd()
        if state == 1:
            state = 4 if u < p14 else 3 if u < p14 + p13 else 1
        elif state == 2:
            state = 3 if u < p23 else 2
        elif state == 3:
            state = 2 if u < p32 else 1 if u < p32 + p31 else 3
        else:
            state = 1
        return state >= 3

    return four_state


# --------------------------------------------------------------------------- decisions


class Decision(NamedTuple):
    """The fate of one sent packet.

    deliver_at_ns: absolute delivery time of each copy; () when dropped, 2 entries when duplicated.
    corrupt_bits: per delivered copy, the bit to flip (already reduced mod size*8), or None.
    dropped_by: "loss" or "queue" when dropped, else None.
    """

    deliver_at_ns: tuple[int, ...]
    corrupt_bits: tuple[int | None, ...]
    dropped_by: str | None


_new_tuple = (
    tuple.__new__
)  # builds a Decision without NamedTuple.__new__'s Python-level call (~2x faster)
_DROPPED_LOSS: Final = Decision((), (), "loss")
_DROPPED_QUEUE: Final = Decision((), (), "queue")
_CLEAN1: Final[tuple[int | None, ...]] = (None,)
_CLEAN2: Final[tuple[int | None, ...]] = (None, None)


@dataclass(frozen=True, slots=True)
class NetemStats:
    """Counters of one model. `reordered`: copies delivered earlier than an earlier-sent copy."""

    sent: int = 0
    delivered: int = 0
    dropped_loss: int = 0
    dropped_queue: int = 0
    duplicated: int = 0
    corrupted: int = 0
    reordered: int = 0
    queue_peak: int = 0

    @property
    def dropped(self) -> int:
        """Packets dropped for any reason."""
        return self.dropped_loss + self.dropped_queue

    def __add__(self, other: NetemStats) -> NetemStats:
        """Sum of two links' counters (the peak is the larger peak)."""
        values = {f.name: getattr(self, f.name) + getattr(other, f.name) for f in fields(self)}
        values["queue_peak"] = max(self.queue_peak, other.queue_peak)
        return NetemStats(**values)


class NetemModel:
    """One direction of one link: pure, seeded, time passed in.

    `decide` must be called once per sent packet with non-decreasing `now_ns`.
    """

    __slots__ = (
        "_bits_rng",
        "_corrupt",
        "_delay_f",
        "_dup",
        "_dup_jitter",
        "_fifo",
        "_jitter",
        "_last_delivery",
        "_last_departure",
        "_limit",
        "_lose",
        "_max_delivery",
        "_n_corrupted",
        "_n_delivered",
        "_n_dropped_loss",
        "_n_dropped_queue",
        "_n_duplicated",
        "_n_reordered",
        "_n_sent",
        "_perfect",
        "_queue",
        "_queue_peak",
        "_rate",
        "seed",
        "spec",
    )

    def __init__(self, spec: NetemSpec, seed: int) -> None:
        if not isinstance(spec, NetemSpec):
            raise NetemSpecError(f"NetemModel needs a NetemSpec, got {type(spec).__name__}")
        self.spec: Final = spec
        self.seed: Final = int(seed)
        self._perfect = spec.is_perfect
        self._lose = _loss_process(spec.loss, _stream(seed, "loss"))
        self._delay_f = float(spec.delay_ns)
        self._jitter: Callable[[], float] | None = None
        self._dup_jitter: Callable[[], float] | None = None
        if spec.jitter_ns > 0:
            self._jitter = _jitter_sampler(spec, _stream(seed, "delay"), correlated=True)
            # A duplicate is a clone re-sent through the link (as in tc): it gets its own,
            # independent delay from its own stream, so it never shifts the originals' delays.
            self._dup_jitter = _jitter_sampler(
                spec, _stream(seed, "duplicate-delay"), correlated=False
            )
        self._dup = _bernoulli(
            spec.duplicate, spec.duplicate_correlation, _stream(seed, "duplicate")
        )
        corrupt_rng = _stream(seed, "corrupt")
        self._corrupt = _bernoulli(spec.corrupt, spec.corrupt_correlation, corrupt_rng)
        self._bits_rng = corrupt_rng.getrandbits
        self._rate = spec.rate_bps
        self._limit = spec.queue_limit
        self._queue: deque[int] = deque()  # departure times of packets held by the bottleneck
        self._last_departure = -(2**62)
        self._fifo = spec.ordering == "fifo"
        self._last_delivery = -(2**62)
        self._max_delivery = -(2**62)
        self._n_sent = self._n_delivered = self._n_dropped_loss = self._n_dropped_queue = 0
        self._n_duplicated = self._n_corrupted = self._n_reordered = self._queue_peak = 0

    def __repr__(self) -> str:
        return f"NetemModel({str(self.spec)!r}, seed={self.seed})"

    @property
    def stats(self) -> NetemStats:
        """A snapshot of the counters."""
        return NetemStats(
            sent=self._n_sent,
            delivered=self._n_delivered,
            dropped_loss=self._n_dropped_loss,
            dropped_queue=self._n_dropped_queue,
            duplicated=self._n_duplicated,
            corrupted=self._n_corrupted,
            reordered=self._n_reordered,
            queue_peak=self._queue_peak,
        )

    def _enqueue(self, now_ns: int, size_bytes: int) -> int | None:
        """Departure time from the bottleneck, or None when the queue is full (tail drop)."""
        queue = self._queue
        while queue and queue[0] <= now_ns:
            queue.popleft()
        if len(queue) >= self._limit:
            return None
        rate = self._rate
        assert rate is not None
        start = now_ns if now_ns > self._last_departure else self._last_departure
        departure = start + (size_bytes * 8_000_000_000 + rate - 1) // rate
        queue.append(departure)
        self._last_departure = departure
        if len(queue) > self._queue_peak:
            self._queue_peak = len(queue)
        return departure

    def _deliver_time(self, base_ns: int, delay: float) -> int:
        at = base_ns + int(delay + 0.5) if delay > 0.0 else base_ns  # delay is clipped at 0
        if self._fifo:
            if at < self._last_delivery:
                at = self._last_delivery
            self._last_delivery = at
        elif at < self._max_delivery:
            self._n_reordered += 1
            return at
        if at > self._max_delivery:
            self._max_delivery = at
        return at

    def decide(self, now_ns: int, size_bytes: int) -> Decision:
        """The fate of a packet of `size_bytes` sent at `now_ns` (absolute times, ns)."""
        self._n_sent += 1
        if self._perfect:
            self._n_delivered += 1
            return _new_tuple(Decision, ((now_ns,), _CLEAN1, None))
        # Every stream advances once per packet, in a fixed order, whatever happens next.
        lost = self._lose is not None and self._lose()
        jitter = self._jitter
        delay = self._delay_f + jitter() if jitter is not None else self._delay_f
        duplicated = self._dup is not None and self._dup()
        bit: int | None = None
        if self._corrupt is not None and self._corrupt():
            raw = self._bits_rng(32)
            if size_bytes > 0:
                bit = raw % (size_bytes * 8)
        if lost:
            self._n_dropped_loss += 1
            return _DROPPED_LOSS
        base = now_ns
        if self._rate is not None:
            departure = self._enqueue(now_ns, size_bytes)
            if departure is None:
                self._n_dropped_queue += 1
                return _DROPPED_QUEUE
            base = departure
        at = self._deliver_time(base, delay)
        if bit is not None:
            self._n_corrupted += 1
        if duplicated:
            copy_base: int | None = now_ns
            if self._rate is not None:
                copy_base = self._enqueue(now_ns, size_bytes)
            if copy_base is not None:
                dup_jitter = self._dup_jitter
                copy_delay = (
                    self._delay_f + dup_jitter() if dup_jitter is not None else self._delay_f
                )
                copy_at = self._deliver_time(copy_base, copy_delay)
                self._n_duplicated += 1
                self._n_delivered += 2
                return _new_tuple(
                    Decision, ((at, copy_at), _CLEAN2 if bit is None else (bit, None), None)
                )
        self._n_delivered += 1
        return _new_tuple(Decision, ((at,), _CLEAN1 if bit is None else (bit,), None))


def flip_bit(data: bytes, bit: int) -> bytes:
    """`data` with bit number `bit % (8*len)` flipped (bit 0 = least significant bit of byte 0).

    Empty data has no bit to flip and is returned unchanged.
    """
    if not data:
        return data
    bit %= len(data) * 8
    out = bytearray(data)
    out[bit >> 3] ^= 1 << (bit & 7)
    return bytes(out)


# --------------------------------------------------------------------------- link matrix

_NO_OVERRIDES: Final[Mapping[tuple[int, int], NetemSpec]] = MappingProxyType({})


class LinkMatrix:
    """Specs per direction and per peer pair: `default` unless (src, dst) is overridden.

    Asymmetric links are allowed: (1, 2) and (2, 1) are independent entries.
    """

    __slots__ = ("default", "overrides")

    def __init__(
        self, default: NetemSpec, overrides: Mapping[tuple[int, int], NetemSpec] = _NO_OVERRIDES
    ) -> None:
        if not isinstance(default, NetemSpec):
            raise NetemSpecError(
                f"default link spec must be a NetemSpec, got {type(default).__name__}"
            )
        checked: dict[tuple[int, int], NetemSpec] = {}
        for key, spec in overrides.items():
            if not (
                isinstance(key, tuple) and len(key) == 2 and all(isinstance(k, int) for k in key)
            ):
                raise NetemSpecError(
                    f"link override key must be a (src, dst) pair of ints, got {key!r}"
                )
            if key[0] == key[1]:
                raise NetemSpecError(f"link override {key!r} links a peer to itself")
            if not isinstance(spec, NetemSpec):
                raise NetemSpecError(
                    f"link override {key!r} must be a NetemSpec, got {type(spec).__name__}"
                )
            checked[key] = spec
        self.default: Final = default
        self.overrides: Final[Mapping[tuple[int, int], NetemSpec]] = MappingProxyType(checked)

    def __repr__(self) -> str:
        return f"LinkMatrix({self.default!r}, {dict(self.overrides)!r})"

    def spec(self, src: int, dst: int) -> NetemSpec:
        """The spec of the direction src -> dst."""
        return self.overrides.get((src, dst), self.default)

    def models(self, peers: Sequence[int], seed: int) -> dict[tuple[int, int], NetemModel]:
        """One model per ordered pair of distinct peers, seeded from (seed, src, dst).

        The per-link seed depends only on the pair, not on the order or number of peers,
        so adding a peer does not change the existing links' decisions.
        """
        if len(set(peers)) != len(peers):
            raise NetemSpecError(f"peer ids must be distinct, got {list(peers)!r}")
        known = set(peers)
        for src, dst in self.overrides:
            if src not in known or dst not in known:
                raise NetemSpecError(
                    f"link override ({src}, {dst}) names a peer not in {sorted(known)!r}"
                )
        return {
            (src, dst): NetemModel(self.spec(src, dst), derive_seed(seed, "link", src, dst))
            for src in peers
            for dst in peers
            if src != dst
        }
