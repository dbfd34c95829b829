"""NetemSpec: validation, the tc-netem grammar (parse/format round trip) and the short CLI form."""

from __future__ import annotations

import contextlib

import pytest
from hypothesis import given
from hypothesis import strategies as st

from wavepeer.errors import NetemOptionError, NetemSpecError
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

MS = 1_000_000


def test_default_spec_is_a_perfect_link() -> None:
    spec = NetemSpec()
    assert spec.is_perfect
    assert spec.loss == NoLoss()
    assert parse_netem("") == spec
    assert format_netem(spec) == ""
    assert not NetemSpec(delay_ns=1).is_perfect


def test_the_briefs_example() -> None:
    spec = parse_netem("delay 200ms 10ms 25% distribution normal loss gemodel 1% 30%")
    assert spec.delay_ns == 200 * MS
    assert spec.jitter_ns == 10 * MS
    assert spec.delay_correlation == 0.25
    assert spec.distribution == "normal"
    # tc's defaults for the omitted 1-h and 1-k: 100% and 0%.
    assert spec.loss == GilbertElliott(p=0.01, r=0.30, one_minus_h=1.0, one_minus_k=0.0)


def test_tc_defaults_of_the_loss_models() -> None:
    # gemodel p alone: r = 1 - p, which is Bernoulli(p) loss, as tc sets it.
    assert parse_netem("loss gemodel 2%").loss == GilbertElliott(0.02, 0.98, 1.0, 0.0)
    assert parse_netem("loss state 3%").loss == FourStateLoss(0.03, 0.97, 0.0, 1.0, 0.0)
    assert parse_netem("loss state 1% 20% 5%").loss == FourStateLoss(0.01, 0.20, 0.05, 1.0, 0.0)
    assert parse_netem("loss random 1% 25%").loss == RandomLoss(0.01, 0.25)
    assert parse_netem("drop 0.5%").loss == RandomLoss(0.005)
    assert parse_netem("loss 100%").loss == RandomLoss(1.0)


def test_other_keywords() -> None:
    spec = parse_netem(
        "limit 50 latency 5ms duplicate 1% 10% corrupt 0.1% rate 1Mbit ordering fifo"
    )
    assert spec == NetemSpec(
        delay_ns=5 * MS,
        queue_limit=50,
        duplicate=0.01,
        duplicate_correlation=0.10,
        corrupt=0.001,
        rate_bps=1_000_000,
        ordering="fifo",
    )


@pytest.mark.parametrize(
    ("text", "token"),
    [
        ("delay 20xs", "20xs"),
        ("delay 200", "200"),  # a time needs a unit
        ("delay 10ms 5ms 120%", "120%"),
        ("delay", "delay"),
        ("distribution gamma", "gamma"),
        ("loss 1.5.1%", "1.5.1%"),
        ("loss gemodel abc", "abc"),
        ("loss bernoulli 1%", "bernoulli"),
        ("loss state 80% 10% 95%", "p31 + p32"),
        ("duplicate lots", "lots"),
        ("corrupt 200%", "200%"),
        ("rate 1Mb", "1Mb"),
        ("rate 1Mbit 20", "overhead"),
        ("limit 0", "0"),
        ("limit many", "many"),
        ("ordering random", "random"),
        ("reorder 25%", "reorder"),
        ("frobnicate 3", "frobnicate"),
        ("delay 1ms delay 2ms", "delay"),
        ("loss 1% drop 2%", "drop"),
    ],
)
def test_bad_specs_name_the_token(text: str, token: str) -> None:
    with pytest.raises(NetemSpecError) as info:
        parse_netem(text)
    message = str(info.value)
    assert token in message
    assert "\n" not in message


@pytest.mark.parametrize(
    "kwargs",
    [
        {"delay_ns": -1},
        {"jitter_ns": -5},
        {"delay_correlation": 1.5},
        {"duplicate": -0.1},
        {"corrupt": float("nan")},
        {"queue_limit": 0},
        {"rate_bps": 0},
        {"distribution": "gamma"},
        {"ordering": "random"},
        {"delay_ns": 1.5},
    ],
)
def test_invalid_fields_raise(kwargs: dict[str, object]) -> None:
    with pytest.raises(NetemSpecError):
        NetemSpec(**kwargs)  # type: ignore[arg-type]


def test_loss_model_validation() -> None:
    with pytest.raises(NetemSpecError, match="loss probability"):
        RandomLoss(1.2)
    with pytest.raises(NetemSpecError, match="gemodel r"):
        GilbertElliott(0.1, -0.1)
    with pytest.raises(NetemSpecError, match="p13"):
        FourStateLoss(0.7, 0.1, p14=0.5)


def test_gilbert_elliott_from_rate_and_burst() -> None:
    ge = GilbertElliott.from_rate_and_burst(0.05, 4.0)
    assert ge.r == pytest.approx(0.25)
    assert ge.loss_rate == pytest.approx(0.05)
    assert ge.mean_bad_sojourn == pytest.approx(4.0)
    assert (ge.one_minus_h, ge.one_minus_k) == (1.0, 0.0)
    assert GilbertElliott.from_rate_and_burst(0.0, 3.0).loss_rate == 0.0
    with pytest.raises(NetemSpecError, match="impossible"):
        GilbertElliott.from_rate_and_burst(0.9, 1.0)
    with pytest.raises(NetemSpecError, match="burst"):
        GilbertElliott.from_rate_and_burst(0.1, 0.5)
    with pytest.raises(NetemSpecError, match="loss rate"):
        GilbertElliott.from_rate_and_burst(1.0, 3.0)


def test_general_gilbert_elliott_loss_rate() -> None:
    ge = GilbertElliott(p=0.1, r=0.4, one_minus_h=0.8, one_minus_k=0.02)
    assert ge.loss_rate == pytest.approx(0.8 * 0.02 + 0.2 * 0.8)


# ---------------------------------------------------------------- round trip (hypothesis)

probabilities = st.one_of(
    st.sampled_from([0.0, 0.001, 0.01, 0.25, 0.5, 1.0]),
    st.floats(min_value=0.0, max_value=1.0, allow_nan=False),
)


@st.composite
def loss_models(draw: st.DrawFn) -> LossModel:
    kind = draw(st.sampled_from(["none", "random", "ge", "ge-burst", "four"]))
    if kind == "none":
        return NoLoss()
    if kind == "random":
        return RandomLoss(draw(probabilities), draw(probabilities))
    if kind == "ge":
        return GilbertElliott(
            draw(probabilities), draw(probabilities), draw(probabilities), draw(probabilities)
        )
    if kind == "ge-burst":
        rate = draw(st.floats(min_value=0.0, max_value=0.5))
        return GilbertElliott.from_rate_and_burst(
            rate, draw(st.floats(min_value=1.0, max_value=50.0))
        )
    p13 = draw(st.floats(min_value=0.0, max_value=0.5))
    p31 = draw(st.floats(min_value=0.0, max_value=0.5))
    return FourStateLoss(
        p13, p31, draw(st.floats(0.0, 0.5)), draw(probabilities), draw(st.floats(0.0, 0.5))
    )


durations = st.one_of(
    st.sampled_from([0, 1, 1_000, 10 * MS, 200 * MS, 2_000 * MS]),
    st.integers(min_value=0, max_value=10**12),
)

specs = st.builds(
    NetemSpec,
    delay_ns=durations,
    jitter_ns=durations,
    delay_correlation=probabilities,
    distribution=st.sampled_from(["uniform", "normal", "pareto", "paretonormal"]),
    loss=loss_models(),
    duplicate=probabilities,
    corrupt=probabilities,
    rate_bps=st.one_of(st.none(), st.integers(min_value=1, max_value=10**11)),
    queue_limit=st.integers(min_value=1, max_value=100_000),
    ordering=st.sampled_from(["jitter", "fifo"]),
    duplicate_correlation=probabilities,
    corrupt_correlation=probabilities,
)


@given(specs)
def test_format_parse_round_trip(spec: NetemSpec) -> None:
    text = format_netem(spec)
    assert parse_netem(text) == spec
    assert format_netem(parse_netem(text)) == text


@given(st.text(alphabet="delaylosgemod%0123456789.ms ", max_size=40))
def test_parse_never_crashes_on_junk(text: str) -> None:
    with contextlib.suppress(NetemSpecError):
        parse_netem(text)


# ---------------------------------------------------------------- short CLI form


def test_short_form() -> None:
    spec = spec_from_options(delay="200ms", jitter="10ms", loss="1%")
    assert spec == NetemSpec(delay_ns=200 * MS, jitter_ns=10 * MS, loss=RandomLoss(0.01))
    assert spec_from_options(delay="200") == NetemSpec(delay_ns=200 * MS)  # bare number: ms
    assert spec_from_options(delay=5, loss=0.02) == NetemSpec(delay_ns=5, loss=RandomLoss(0.02))
    assert spec_from_options() == NetemSpec()


def test_short_form_burst_gives_gilbert_elliott() -> None:
    spec = spec_from_options(loss="2%", burst="3")
    assert spec.loss == GilbertElliott.from_rate_and_burst(0.02, 3.0)
    spec = spec_from_options(loss="1%", loss_correlation="25%")
    assert spec.loss == RandomLoss(0.01, 0.25)


def test_short_form_all_options() -> None:
    spec = spec_from_options(
        delay="50ms", jitter="5ms", correlation="25%", distribution="pareto", duplicate="1%",
        corrupt="0.1%", rate="1Mbit", limit="20", ordering="fifo",
    )  # fmt: skip
    assert spec == parse_netem(
        "delay 50ms 5ms 25% distribution pareto duplicate 1% corrupt 0.1% rate 1Mbit limit 20 ordering fifo"
    )


def test_short_form_overrides_a_base() -> None:
    base = parse_netem("delay 100ms 10ms loss 1%")
    spec = spec_from_options(jitter="0ms", base=base)
    assert spec == NetemSpec(delay_ns=100 * MS, loss=RandomLoss(0.01))
    assert spec_from_options(burst=2, base=base).loss == GilbertElliott.from_rate_and_burst(
        0.01, 2.0
    )


@pytest.mark.parametrize(
    ("kwargs", "option"),
    [
        ({"delay": "20xs"}, "delay"),
        ({"jitter": "-3ms"}, "jitter"),
        ({"delay": -1}, "delay"),
        ({"loss": "150%"}, "loss"),
        ({"loss": 1.5}, "loss"),
        ({"loss": "1%", "burst": "x"}, "burst"),
        ({"loss": "60%", "burst": 1}, "burst"),
        ({"loss": "1%", "burst": 2, "loss_correlation": "5%"}, "burst"),
        ({"distribution": "gamma"}, "distribution"),
        ({"rate": "fast"}, "rate"),
        ({"rate": 0}, "rate"),
        ({"limit": "0"}, "limit"),
        ({"ordering": "lifo"}, "ordering"),
        ({"correlation": "200%"}, "correlation"),
        ({"duplicate": "x"}, "duplicate"),
    ],
)
def test_short_form_errors_name_the_option(kwargs: dict[str, object], option: str) -> None:
    with pytest.raises(NetemOptionError) as info:
        spec_from_options(**kwargs)  # type: ignore[arg-type]
    assert info.value.option == option
    assert str(info.value).startswith(f"{option}: ")
    assert isinstance(info.value, NetemSpecError)


def test_str_is_the_grammar() -> None:
    assert str(parse_netem("delay 10ms loss 1%")) == "delay 10ms loss 1%"
    assert str(NetemSpec()) == "(perfect link)"
