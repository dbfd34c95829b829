"""Durations, percentages and rates: the words shared by the netem grammar and the CLI."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from wavepeer.errors import ConfigError, NetemSpecError
from wavepeer.netem.units import (
    format_duration_ns,
    format_percent,
    format_rate_bps,
    looks_numeric,
    parse_duration_ns,
    parse_percent,
    parse_rate_bps,
)


@pytest.mark.parametrize(
    ("text", "ns"),
    [
        ("200ms", 200_000_000),
        ("0.2s", 200_000_000),
        ("2s", 2_000_000_000),
        ("10us", 10_000),
        ("1500us", 1_500_000),
        ("1.5ms", 1_500_000),
        ("7ns", 7),
        ("3sec", 3_000_000_000),
        ("4msec", 4_000_000),
        ("5usecs", 5_000),
        ("20MS", 20_000_000),
        ("1e-3s", 1_000_000),
        (" 250ms ", 250_000_000),
        ("0", 0),
    ],
)
def test_duration_examples(text: str, ns: int) -> None:
    assert parse_duration_ns(text) == ns


def test_bare_duration_takes_the_default_unit() -> None:
    assert parse_duration_ns("200") == 200_000_000
    assert parse_duration_ns("200", default_unit="us") == 200_000
    assert parse_duration_ns("0.5", default_unit="s") == 500_000_000


@pytest.mark.parametrize("text", ["20xs", "abc", "-5ms", "ms", "1.2.3ms", "", "5 m s"])
def test_bad_durations_name_the_token(text: str) -> None:
    with pytest.raises(NetemSpecError) as info:
        parse_duration_ns(text)
    assert repr(text.strip()) in str(info.value) or repr(text) in str(info.value)
    assert "\n" not in str(info.value)


def test_bare_duration_without_default_is_rejected() -> None:
    with pytest.raises(NetemSpecError, match="needs a unit"):
        parse_duration_ns("200", default_unit=None)


def test_spec_errors_are_config_errors() -> None:
    with pytest.raises(ConfigError):
        parse_duration_ns("nope")


@pytest.mark.parametrize(
    ("text", "p"),
    [("1%", 0.01), ("0.5%", 0.005), ("100%", 1.0), ("0%", 0.0), ("25", 0.25), ("12.5%", 0.125)],
)
def test_percent_examples(text: str, p: float) -> None:
    assert parse_percent(text) == pytest.approx(p, abs=0, rel=1e-15)


@pytest.mark.parametrize("text", ["101%", "-1%", "1%%", "x%", "1 %%", "5ms"])
def test_bad_percentages(text: str) -> None:
    with pytest.raises(NetemSpecError) as info:
        parse_percent(text)
    assert repr(text) in str(info.value)


@pytest.mark.parametrize(
    ("text", "bps"),
    [
        ("1Mbit", 1_000_000),
        ("100kbit", 100_000),
        ("2.5mbit", 2_500_000),
        ("1Gbit", 1_000_000_000),
        ("1Kibit", 1024),
        ("1mbps", 8_000_000),  # tc: "bps" is BYTES per second
        ("64KBps", 512_000),
        ("9600", 9600),
        ("300bit", 300),
    ],
)
def test_rate_examples(text: str, bps: int) -> None:
    assert parse_rate_bps(text) == bps


@pytest.mark.parametrize("text", ["0bit", "1Mb", "fast", "-1mbit", "0.01bit"])
def test_bad_rates(text: str) -> None:
    with pytest.raises(NetemSpecError) as info:
        parse_rate_bps(text)
    assert repr(text) in str(info.value)


def test_formatting_is_short() -> None:
    assert format_duration_ns(200_000_000) == "200ms"
    assert format_duration_ns(1_500_000) == "1500us"
    assert format_duration_ns(2_000_000_000) == "2s"
    assert format_duration_ns(0) == "0s"
    assert format_duration_ns(7) == "7ns"
    assert format_percent(0.01) == "1%"
    assert format_percent(0.25) == "25%"
    assert format_rate_bps(1_000_000) == "1Mbit"
    assert format_rate_bps(1_500_000) == "1500Kbit"


def test_looks_numeric_follows_tc() -> None:
    assert looks_numeric("10ms") and looks_numeric("25%") and looks_numeric(".5")
    assert not looks_numeric("distribution") and not looks_numeric("loss")


@given(st.integers(min_value=0, max_value=10**15))
def test_duration_round_trip(ns: int) -> None:
    assert parse_duration_ns(format_duration_ns(ns), default_unit=None) == ns


@given(st.floats(min_value=0.0, max_value=1.0, allow_nan=False))
def test_percent_round_trip(p: float) -> None:
    assert parse_percent(format_percent(p)) == p


@given(st.integers(min_value=1, max_value=10**13))
def test_rate_round_trip(bps: int) -> None:
    assert parse_rate_bps(format_rate_bps(bps)) == bps
