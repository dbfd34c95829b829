"""What a link does to packets, as a value: `NetemSpec`, its tc-netem grammar and the short CLI form.

The spec is a frozen value (hashable, comparable) validated on construction, so that a
bad configuration fails where it is written, with a one-line `NetemSpecError` that names
the bad token, and never later inside a relay or a simulation.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Final, Literal, TypeAlias, TypeVar, get_args

from wavepeer.errors import NetemOptionError, NetemSpecError
from wavepeer.netem.units import (
    format_duration_ns,
    format_percent,
    format_rate_bps,
    looks_numeric,
    parse_duration_ns,
    parse_percent,
    parse_rate_bps,
)

__all__ = [
    "DEFAULT_QUEUE_LIMIT",
    "Distribution",
    "FourStateLoss",
    "GilbertElliott",
    "LossModel",
    "NetemSpec",
    "NoLoss",
    "Ordering",
    "RandomLoss",
    "format_netem",
    "parse_netem",
    "spec_from_options",
]

Distribution: TypeAlias = Literal["uniform", "normal", "pareto", "paretonormal"]
Ordering: TypeAlias = Literal["jitter", "fifo"]
DISTRIBUTIONS: Final[tuple[str, ...]] = get_args(Distribution)
ORDERINGS: Final[tuple[str, ...]] = get_args(Ordering)
DEFAULT_QUEUE_LIMIT: Final = 1000  # tc-netem's default "limit"


def _check_prob(name: str, value: float) -> None:
    if not isinstance(value, int | float) or not 0.0 <= value <= 1.0 or math.isnan(value):
        raise NetemSpecError(f"{name} must be a probability in [0, 1], got {value!r}")


# --------------------------------------------------------------------------- loss models


@dataclass(frozen=True, slots=True)
class NoLoss:
    """No packet is lost (the neutral loss model)."""

    @property
    def loss_rate(self) -> float:
        """Long-run fraction of packets lost."""
        return 0.0


@dataclass(frozen=True, slots=True)
class RandomLoss:
    """Each packet is lost with probability `p`; `correlation` is the lag-1 correlation of losses.

    Unlike tc (whose correlation changes the loss rate), the correlated process here is a
    two-state Markov chain built so that the loss rate stays exactly `p`.
    """

    p: float
    correlation: float = 0.0

    def __post_init__(self) -> None:
        _check_prob("loss probability", self.p)
        _check_prob("loss correlation", self.correlation)

    @property
    def loss_rate(self) -> float:
        """Long-run fraction of packets lost."""
        return float(self.p)


@dataclass(frozen=True, slots=True)
class GilbertElliott:
    """Two-state (Good/Bad) burst-loss model with tc's `gemodel p r 1-h 1-k` parameters.

    p: P(Good -> Bad); r: P(Bad -> Good); one_minus_h: loss probability in Bad;
    one_minus_k: loss probability in Good. The chain starts in Good, as tc's does.
    """

    p: float
    r: float
    one_minus_h: float = 1.0
    one_minus_k: float = 0.0

    def __post_init__(self) -> None:
        _check_prob("gemodel p", self.p)
        _check_prob("gemodel r", self.r)
        _check_prob("gemodel 1-h", self.one_minus_h)
        _check_prob("gemodel 1-k", self.one_minus_k)

    @classmethod
    def from_rate_and_burst(cls, loss_rate: float, mean_burst: float) -> GilbertElliott:
        """Simple Gilbert model (lossless Good, lossy Bad) with this loss rate and mean loss-run length.

        Mean burst B gives r = 1/B; the stationary loss rate pi_B = p/(p+r) gives p = L r/(1-L).
        """
        if not isinstance(loss_rate, int | float) or not 0.0 <= loss_rate < 1.0:
            raise NetemSpecError(
                f"loss rate must lie in [0, 1) for a burst model, got {loss_rate!r}"
            )
        if (
            not isinstance(mean_burst, int | float)
            or not mean_burst >= 1.0
            or math.isinf(mean_burst)
        ):
            raise NetemSpecError(
                f"mean burst length must be a finite number >= 1 packet, got {mean_burst!r}"
            )
        r = 1.0 / mean_burst
        p = loss_rate * r / (1.0 - loss_rate)
        if p > 1.0:
            raise NetemSpecError(
                f"loss rate {loss_rate!r} with mean burst {mean_burst!r} is impossible "
                f"(needs P(good->bad) = {p:.3g} > 1); use a longer burst"
            )
        return cls(p=p, r=r, one_minus_h=1.0, one_minus_k=0.0)

    @property
    def loss_rate(self) -> float:
        """Stationary fraction of packets lost: pi_G (1-k) + pi_B (1-h)."""
        if self.p + self.r == 0.0:
            return float(self.one_minus_k)  # stuck in the starting Good state
        pi_bad = self.p / (self.p + self.r)
        return (1.0 - pi_bad) * self.one_minus_k + pi_bad * self.one_minus_h

    @property
    def mean_bad_sojourn(self) -> float:
        """Mean number of packets per visit to Bad (= mean loss-run length when 1-h = 1, 1-k = 0)."""
        return math.inf if self.r == 0.0 else 1.0 / self.r


@dataclass(frozen=True, slots=True)
class FourStateLoss:
    """tc's four-state Markov loss model (`loss state p13 p31 p32 p23 p14`, Salsano et al.).

    States: 1 = received in a gap, 2 = received in a burst, 3 = lost in a burst,
    4 = isolated loss. A packet is lost when the chain enters state 3 or 4. Starts in 1.
    """

    p13: float
    p31: float
    p32: float = 0.0
    p23: float = 1.0
    p14: float = 0.0

    def __post_init__(self) -> None:
        for name in ("p13", "p31", "p32", "p23", "p14"):
            _check_prob(f"state {name}", getattr(self, name))
        if self.p13 + self.p14 > 1.0:
            raise NetemSpecError(
                f"state p13 + p14 must not exceed 100%, got {self.p13!r} + {self.p14!r}"
            )
        if self.p31 + self.p32 > 1.0:
            raise NetemSpecError(
                f"state p31 + p32 must not exceed 100%, got {self.p31!r} + {self.p32!r}"
            )


LossModel: TypeAlias = NoLoss | RandomLoss | GilbertElliott | FourStateLoss


# --------------------------------------------------------------------------- the spec


@dataclass(frozen=True, slots=True)
class NetemSpec:
    """One direction of one link. Every field has a neutral default: `NetemSpec()` is a perfect link.

    delay_ns/jitter_ns: mean delay and the jitter scale (the half-width for uniform, the
    standard deviation for normal, tc's table scale for pareto and paretonormal).
    delay_correlation: lag-1 correlation of successive delays (0..1), variance preserved.
    duplicate/corrupt: probabilities, with optional lag-1 correlations.
    rate_bps: bottleneck rate (serialization delay size*8/rate) with a tail-drop queue of
    `queue_limit` packets. ordering: "jitter" lets packets overtake as jitter implies,
    "fifo" never reorders (at the price of a larger mean delay).
    """

    delay_ns: int = 0
    jitter_ns: int = 0
    delay_correlation: float = 0.0
    distribution: Distribution = "uniform"
    loss: LossModel = NoLoss()
    duplicate: float = 0.0
    corrupt: float = 0.0
    rate_bps: int | None = None
    queue_limit: int = DEFAULT_QUEUE_LIMIT
    ordering: Ordering = "jitter"
    duplicate_correlation: float = 0.0
    corrupt_correlation: float = 0.0

    def __post_init__(self) -> None:
        for name in ("delay_ns", "jitter_ns", "queue_limit"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool):
                raise NetemSpecError(f"{name} must be an integer, got {value!r}")
        if self.delay_ns < 0:
            raise NetemSpecError(f"delay must not be negative, got {self.delay_ns} ns")
        if self.jitter_ns < 0:
            raise NetemSpecError(f"jitter must not be negative, got {self.jitter_ns} ns")
        if self.queue_limit < 1:
            raise NetemSpecError(f"limit must be at least 1 packet, got {self.queue_limit}")
        _check_prob("delay correlation", self.delay_correlation)
        _check_prob("duplicate probability", self.duplicate)
        _check_prob("corrupt probability", self.corrupt)
        _check_prob("duplicate correlation", self.duplicate_correlation)
        _check_prob("corrupt correlation", self.corrupt_correlation)
        if self.distribution not in DISTRIBUTIONS:
            raise NetemSpecError(
                f"unknown distribution {self.distribution!r} (use {', '.join(DISTRIBUTIONS)})"
            )
        if self.ordering not in ORDERINGS:
            raise NetemSpecError(f"unknown ordering {self.ordering!r} (use jitter or fifo)")
        if not isinstance(self.loss, NoLoss | RandomLoss | GilbertElliott | FourStateLoss):
            raise NetemSpecError(f"loss must be a loss model, got {self.loss!r}")
        if self.rate_bps is not None and (
            not isinstance(self.rate_bps, int)
            or isinstance(self.rate_bps, bool)
            or self.rate_bps < 1
        ):
            raise NetemSpecError(
                f"rate must be a positive integer in bit/s or None, got {self.rate_bps!r}"
            )

    @property
    def is_perfect(self) -> bool:
        """True if this link delivers every packet at once, unchanged and in order."""
        return self == _PERFECT or (self.ordering == "fifo" and self == _PERFECT_FIFO)

    def __str__(self) -> str:
        return format_netem(self) or "(perfect link)"


_PERFECT: Final = NetemSpec()
_PERFECT_FIFO: Final = NetemSpec(ordering="fifo")


# --------------------------------------------------------------------------- tc grammar


class _Tokens:
    """A cursor over the whitespace-separated words of a spec."""

    __slots__ = ("i", "words")

    def __init__(self, text: str) -> None:
        self.words = text.split()
        self.i = 0

    def more(self) -> bool:
        return self.i < len(self.words)

    def take(self, after: str) -> str:
        if self.i >= len(self.words):
            raise NetemSpecError(f"{after!r} needs a value")
        word = self.words[self.i]
        self.i += 1
        return word

    def take_number_if_any(self) -> str | None:
        if self.i < len(self.words) and looks_numeric(self.words[self.i]):
            return self.take("")
        return None


def _pct(tok: str, keyword: str) -> float:
    try:
        return parse_percent(tok, what=f"{keyword} percentage")
    except NetemSpecError as exc:
        raise NetemSpecError(f"{exc} (after {keyword!r})") from None


def _time(tok: str, keyword: str) -> int:
    try:
        return parse_duration_ns(tok, default_unit=None, what=f"{keyword} time")
    except NetemSpecError as exc:
        raise NetemSpecError(f"{exc} (after {keyword!r})") from None


def _optional_pcts(tokens: _Tokens, keyword: str, n: int) -> list[float]:
    values: list[float] = []
    while len(values) < n:
        tok = tokens.take_number_if_any()
        if tok is None:
            break
        values.append(_pct(tok, keyword))
    return values


def _parse_loss(tokens: _Tokens, keyword: str) -> LossModel:
    head = tokens.take(keyword)
    if head == "gemodel":
        p = _pct(tokens.take("loss gemodel"), "loss gemodel")
        rest = _optional_pcts(tokens, "loss gemodel", 3)
        defaults = [1.0 - p, 1.0, 0.0]  # tc: r = 1-p (Bernoulli), 1-h = 100%, 1-k = 0%
        r, one_minus_h, one_minus_k = rest + defaults[len(rest) :]
        return GilbertElliott(p, r, one_minus_h, one_minus_k)
    if head == "state":
        p13 = _pct(tokens.take("loss state"), "loss state")
        rest = _optional_pcts(tokens, "loss state", 4)
        defaults = [1.0 - p13, 0.0, 1.0, 0.0]  # tc's defaults: Bernoulli(p13)
        p31, p32, p23, p14 = rest + defaults[len(rest) :]
        return FourStateLoss(p13, p31, p32, p23, p14)
    if head == "random":
        head = tokens.take("loss random")
    elif not looks_numeric(head):
        raise NetemSpecError(
            f"unknown loss model {head!r} (use a percentage, random, gemodel or state)"
        )
    p = _pct(head, keyword)
    corr = _optional_pcts(tokens, keyword, 1)
    return RandomLoss(p, corr[0] if corr else 0.0)


_UNSUPPORTED: Final = {
    "reorder": "use 'ordering fifo' or jitter to get reordering",
    "gap": "tc's gap reordering is not modelled",
    "slot": "slotting is not modelled",
    "ecn": "ECN marking is not modelled",
    "seed": "pass the seed to NetemModel instead",
}


def parse_netem(text: str) -> NetemSpec:
    """Parse tc-netem's grammar, e.g. "delay 200ms 10ms 25% distribution normal loss gemodel 1% 30%".

    Supported: limit N; delay|latency TIME [JITTER [CORR]]; distribution NAME;
    loss|drop [random] P [CORR] | loss gemodel p [r [1-h [1-k]]] | loss state p13 [p31 [p32 [p23 [p14]]]];
    duplicate P [CORR]; corrupt P [CORR]; rate RATE; plus the extension "ordering fifo|jitter".
    Times need a unit; a bare percentage is a percentage, as in tc. An empty text is a perfect link.
    """
    tokens = _Tokens(text)
    seen: set[str] = set()
    fields: dict[str, object] = {}
    while tokens.more():
        keyword = tokens.take("")
        canonical = {"latency": "delay", "drop": "loss"}.get(keyword, keyword)
        if canonical in seen:
            raise NetemSpecError(f"{keyword!r} given twice")
        seen.add(canonical)
        if canonical == "delay":
            fields["delay_ns"] = _time(tokens.take(keyword), keyword)
            jitter = tokens.take_number_if_any()
            if jitter is not None:
                fields["jitter_ns"] = _time(jitter, f"{keyword} jitter")
                corr = _optional_pcts(tokens, f"{keyword} correlation", 1)
                if corr:
                    fields["delay_correlation"] = corr[0]
        elif canonical == "distribution":
            name = tokens.take(keyword)
            if name not in DISTRIBUTIONS:
                raise NetemSpecError(
                    f"unknown distribution {name!r} (use {', '.join(DISTRIBUTIONS)})"
                )
            fields["distribution"] = name
        elif canonical == "loss":
            fields["loss"] = _parse_loss(tokens, keyword)
        elif canonical in ("duplicate", "corrupt"):
            fields[canonical] = _pct(tokens.take(keyword), keyword)
            corr = _optional_pcts(tokens, f"{keyword} correlation", 1)
            if corr:
                fields[f"{canonical}_correlation"] = corr[0]
        elif canonical == "rate":
            tok = tokens.take(keyword)
            try:
                fields["rate_bps"] = parse_rate_bps(tok)
            except NetemSpecError as exc:
                raise NetemSpecError(f"{exc} (after 'rate')") from None
            if tokens.take_number_if_any() is not None:
                raise NetemSpecError("rate packet overhead / cell size are not supported")
        elif canonical == "limit":
            tok = tokens.take(keyword)
            if not tok.isdigit() or int(tok) < 1:
                raise NetemSpecError(f"bad limit {tok!r}: expected a packet count >= 1")
            fields["queue_limit"] = int(tok)
        elif canonical == "ordering":
            tok = tokens.take(keyword)
            if tok not in ORDERINGS:
                raise NetemSpecError(f"bad ordering {tok!r}: use jitter or fifo")
            fields["ordering"] = tok
        elif canonical in _UNSUPPORTED:
            raise NetemSpecError(f"unsupported netem option {keyword!r}: {_UNSUPPORTED[canonical]}")
        else:
            raise NetemSpecError(f"unknown netem option {keyword!r}")
    return NetemSpec(**fields)  # type: ignore[arg-type]


def format_netem(spec: NetemSpec) -> str:
    """The tc-netem text of `spec` (only non-default parts); `parse_netem` gives `spec` back."""
    out: list[str] = []
    if spec.queue_limit != DEFAULT_QUEUE_LIMIT:
        out += ["limit", str(spec.queue_limit)]
    if spec.delay_ns or spec.jitter_ns or spec.delay_correlation:
        out += ["delay", format_duration_ns(spec.delay_ns)]
        if spec.jitter_ns or spec.delay_correlation:
            out.append(format_duration_ns(spec.jitter_ns))
            if spec.delay_correlation:
                out.append(format_percent(spec.delay_correlation))
    if spec.distribution != "uniform":
        out += ["distribution", spec.distribution]
    loss = spec.loss
    if isinstance(loss, RandomLoss):
        out += ["loss", format_percent(loss.p)]
        if loss.correlation:
            out.append(format_percent(loss.correlation))
    elif isinstance(loss, GilbertElliott):
        out += ["loss", "gemodel"]
        out += [format_percent(v) for v in (loss.p, loss.r, loss.one_minus_h, loss.one_minus_k)]
    elif isinstance(loss, FourStateLoss):
        out += ["loss", "state"]
        out += [format_percent(v) for v in (loss.p13, loss.p31, loss.p32, loss.p23, loss.p14)]
    for name in ("duplicate", "corrupt"):
        prob: float = getattr(spec, name)
        corr: float = getattr(spec, f"{name}_correlation")
        if prob or corr:
            out += [name, format_percent(prob)]
            if corr:
                out.append(format_percent(corr))
    if spec.rate_bps is not None:
        out += ["rate", format_rate_bps(spec.rate_bps)]
    if spec.ordering != "jitter":
        out += ["ordering", spec.ordering]
    return " ".join(out)


# --------------------------------------------------------------------------- short CLI form


_T = TypeVar("_T")


def _opt(option: str, fn: Callable[[], _T]) -> _T:
    """Run `fn`, re-raising a spec error as a `NetemOptionError` naming `option`."""
    try:
        return fn()
    except NetemOptionError:
        raise
    except NetemSpecError as exc:
        raise NetemOptionError(option, str(exc)) from None


def _duration_opt(option: str, value: str | int) -> int:
    if isinstance(value, bool):
        raise NetemOptionError(option, f"expected a duration, got {value!r}")
    if isinstance(value, int):
        if value < 0:
            raise NetemOptionError(option, f"must not be negative, got {value} ns")
        return value
    return _opt(option, lambda: parse_duration_ns(value, default_unit="ms", what="time"))


def _prob_opt(option: str, value: str | float) -> float:
    if isinstance(value, bool):
        raise NetemOptionError(option, f"expected a percentage, got {value!r}")
    if isinstance(value, int | float):
        if not 0.0 <= value <= 1.0:
            raise NetemOptionError(
                option, f"a numeric value is a probability in [0, 1], got {value!r}"
            )
        return float(value)
    return _opt(option, lambda: parse_percent(value))


def spec_from_options(
    *,
    delay: str | int | None = None,
    jitter: str | int | None = None,
    correlation: str | float | None = None,
    distribution: str | None = None,
    loss: str | float | None = None,
    loss_correlation: str | float | None = None,
    burst: str | float | None = None,
    duplicate: str | float | None = None,
    corrupt: str | float | None = None,
    rate: str | int | None = None,
    limit: str | int | None = None,
    ordering: str | None = None,
    base: NetemSpec | None = None,
) -> NetemSpec:
    """Build a spec from the short CLI form (--delay 200ms --jitter 10ms --loss 1% --burst 3).

    Strings are parsed ("200ms"; a bare duration is in ms; "1%"); ints are ns (durations)
    or bit/s (rate); floats are probabilities in [0, 1]. `burst` (mean loss-run length in
    packets) turns `loss` into a Gilbert-Elliott model. Options left at None keep `base`'s
    value. Errors are `NetemOptionError` whose `.option` names the keyword.
    """
    spec = base if base is not None else NetemSpec()
    fields: dict[str, object] = {}
    if delay is not None:
        fields["delay_ns"] = _duration_opt("delay", delay)
    if jitter is not None:
        fields["jitter_ns"] = _duration_opt("jitter", jitter)
    if correlation is not None:
        fields["delay_correlation"] = _prob_opt("correlation", correlation)
    if distribution is not None:
        if distribution not in DISTRIBUTIONS:
            raise NetemOptionError(
                "distribution",
                f"unknown distribution {distribution!r} (use {', '.join(DISTRIBUTIONS)})",
            )
        fields["distribution"] = distribution
    if loss is not None or loss_correlation is not None or burst is not None:
        if loss is not None:
            p = _prob_opt("loss", loss)
        elif isinstance(spec.loss, FourStateLoss):
            raise NetemOptionError(
                "loss", "give the loss rate explicitly with a four-state base model"
            )
        else:
            p = spec.loss.loss_rate
        if burst is not None and loss_correlation is not None:
            raise NetemOptionError(
                "burst", "give either a loss correlation or a mean burst length, not both"
            )
        if burst is not None:
            try:
                b = float(burst)
            except ValueError:
                raise NetemOptionError(
                    "burst", f"expected a mean burst length in packets, got {burst!r}"
                ) from None
            fields["loss"] = _opt("burst", lambda: GilbertElliott.from_rate_and_burst(p, b))
        else:
            corr = (
                _prob_opt("loss_correlation", loss_correlation)
                if loss_correlation is not None
                else 0.0
            )
            fields["loss"] = _opt("loss", lambda: RandomLoss(p, corr))
    if duplicate is not None:
        fields["duplicate"] = _prob_opt("duplicate", duplicate)
    if corrupt is not None:
        fields["corrupt"] = _prob_opt("corrupt", corrupt)
    if rate is not None:
        if isinstance(rate, bool) or (isinstance(rate, int) and rate < 1):
            raise NetemOptionError("rate", f"must be a positive rate, got {rate!r}")
        fields["rate_bps"] = (
            rate if isinstance(rate, int) else _opt("rate", lambda: parse_rate_bps(str(rate)))
        )
    if limit is not None:
        text = str(limit)
        if isinstance(limit, bool) or not text.isdigit() or int(text) < 1:
            raise NetemOptionError("limit", f"expected a packet count >= 1, got {limit!r}")
        fields["queue_limit"] = int(text)
    if ordering is not None:
        if ordering not in ORDERINGS:
            raise NetemOptionError("ordering", f"use jitter or fifo, got {ordering!r}")
        fields["ordering"] = ordering
    merged = {name: getattr(spec, name) for name in NetemSpec.__dataclass_fields__} | fields
    return _opt("netem", lambda: NetemSpec(**merged))
