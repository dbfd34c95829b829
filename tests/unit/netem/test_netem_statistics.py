"""Seeded statistical checks of the model against theory: loss rates, bursts, delay shapes, correlation.

Every test is deterministic (fixed seeds); the bounds are wide enough (about 4.5 sigma or a
KS level of 0.1%) to hold for other seeds too, and narrow enough to catch a wrong model,
which the "power" tests show by rejecting a deliberately wrong hypothesis.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from statistics import NormalDist

import numpy as np
import pytest

from wavepeer.netem import (
    FourStateLoss,
    GilbertElliott,
    NetemModel,
    NetemSpec,
    RandomLoss,
    parse_netem,
)

MS = 1_000_000
MEAN = 100 * MS
JITTER = 10 * MS
CAP = 32767 / 8192  # tc's int16 table limit, in units of the jitter


def losses(spec: NetemSpec, n: int, seed: int = 1) -> np.ndarray:
    model = NetemModel(spec, seed)
    return np.array([model.decide(i * MS, 100).dropped_by == "loss" for i in range(n)])


def delays(spec: NetemSpec, n: int, seed: int = 1) -> np.ndarray:
    model = NetemModel(spec, seed)
    return np.array(
        [model.decide(i * MS, 100).deliver_at_ns[0] - i * MS for i in range(n)], dtype=float
    )


def within_binomial(count: int, n: int, p: float, z: float = 4.5) -> bool:
    sigma = math.sqrt(n * p * (1 - p))
    return abs(count - n * p) <= z * sigma + 1


def run_lengths(flags: np.ndarray) -> np.ndarray:
    """Lengths of the runs of consecutive True values."""
    padded = np.concatenate([[False], flags, [False]]).astype(np.int8)
    edges = np.diff(padded)
    return np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)


def lag1(x: np.ndarray) -> float:
    return float(np.corrcoef(x[:-1], x[1:])[0, 1])


def ks_statistic(samples: np.ndarray, cdf: Callable[[np.ndarray], np.ndarray]) -> float:
    """Two-sided Kolmogorov-Smirnov distance between the sample and a continuous CDF."""
    x = np.sort(samples)
    n = len(x)
    f = cdf(x)
    return float(max(np.max(np.arange(1, n + 1) / n - f), np.max(f - np.arange(n) / n)))


def ks_critical(n: int) -> float:
    return 1.95 / math.sqrt(n)  # the 0.1% level of the KS distribution


# ----------------------------------------------------------------------- loss


def test_random_loss_rate_is_in_the_binomial_interval() -> None:
    n = 100_000
    for p in (0.001, 0.01, 0.2):
        lost = losses(NetemSpec(loss=RandomLoss(p)), n, seed=3)
        assert within_binomial(int(lost.sum()), n, p), (p, lost.mean())


def test_random_loss_is_uncorrelated_without_correlation() -> None:
    lost = losses(NetemSpec(loss=RandomLoss(0.2)), 100_000, seed=4)
    assert abs(lag1(lost.astype(float))) < 0.015


def test_correlated_loss_keeps_its_rate() -> None:
    # tc's correlated loss lowers the loss rate; here the rate stays p and the lag-1 correlation is rho.
    n = 200_000
    lost = losses(NetemSpec(loss=RandomLoss(0.05, 0.5)), n, seed=5).astype(float)
    assert abs(lost.mean() - 0.05) < 0.005
    assert abs(lag1(lost) - 0.5) < 0.03
    stay = 0.05 * (1 - 0.5) + 0.5  # P(loss | previous lost)
    assert run_lengths(lost.astype(bool)).mean() == pytest.approx(1 / (1 - stay), rel=0.05)


def test_gilbert_elliott_burst_length_and_rate() -> None:
    n = 200_000
    model = GilbertElliott.from_rate_and_burst(0.05, 4.0)
    lost = losses(NetemSpec(loss=model), n, seed=6)
    runs = run_lengths(lost)
    assert abs(lost.mean() - 0.05) < 0.006
    assert runs.mean() == pytest.approx(4.0, rel=0.06)
    # Geometric run lengths: P(run = 1) = r.
    assert np.mean(runs == 1) == pytest.approx(0.25, abs=0.03)


def test_general_gilbert_elliott_stationary_rate() -> None:
    model = GilbertElliott(p=0.05, r=0.3, one_minus_h=0.7, one_minus_k=0.01)
    n = 200_000
    lost = losses(NetemSpec(loss=model), n, seed=7)
    assert abs(lost.mean() - model.loss_rate) < 0.006


def test_gemodel_with_only_p_is_bernoulli() -> None:
    spec = parse_netem("loss gemodel 10%")
    lost = losses(spec, 100_000, seed=8)
    assert within_binomial(int(lost.sum()), len(lost), 0.10)
    assert abs(lag1(lost.astype(float))) < 0.015


def test_four_state_loss_matches_its_stationary_law() -> None:
    m = FourStateLoss(p13=0.02, p31=0.3, p32=0.2, p23=0.4, p14=0.01)
    # Transition matrix of states 1..4 as the model runs it; loss = being in state 3 or 4.
    t = np.array(
        [
            [1 - m.p13 - m.p14, 0.0, m.p13, m.p14],
            [0.0, 1 - m.p23, m.p23, 0.0],
            [m.p31, m.p32, 1 - m.p31 - m.p32, 0.0],
            [1.0, 0.0, 0.0, 0.0],
        ]
    )
    w, v = np.linalg.eig(t.T)
    pi = np.real(v[:, np.argmin(np.abs(w - 1.0))])
    pi = pi / pi.sum()
    expected = pi[2] + pi[3]
    lost = losses(NetemSpec(loss=m), 200_000, seed=9)
    assert abs(lost.mean() - expected) < 0.01
    assert expected > 0.05  # the check is not trivially satisfied by "never lose"


def test_duplicate_and_corrupt_rates() -> None:
    model = NetemModel(parse_netem("duplicate 3% corrupt 2%"), 10)
    n = 100_000
    for i in range(n):
        model.decide(i * MS, 50)
    assert within_binomial(model.stats.duplicated, n, 0.03)
    assert within_binomial(model.stats.corrupted, n, 0.02)


# ----------------------------------------------------------------------- delay shapes

_N01 = NormalDist()


def _pareto_quantile(q: np.ndarray) -> np.ndarray:
    """tc's pareto table: 4/3 (X - 1.5), X = (1-q)^(-1/3), capped at the int16 limit."""
    with np.errstate(divide="ignore"):
        t = ((1.0 - q) ** (-1.0 / 3.0) - 1.5) * 4.0 / 3.0
    return np.minimum(t, CAP)


def _paretonormal_cdf(t: np.ndarray) -> np.ndarray:
    q = np.linspace(1e-7, 1 - 1e-7, 40001)
    normal = np.array([_N01.inv_cdf(float(v)) for v in q])
    quantile = np.clip((normal + 3.0 * _pareto_quantile(q)) / 4.0, -4.0, CAP)
    return np.interp(t, quantile, q, left=0.0, right=1.0)


def _pareto_cdf(t: np.ndarray) -> np.ndarray:
    x = np.maximum(1.5 + 0.75 * t, 1.0)
    return np.where(t >= CAP, 1.0, 1.0 - x**-3.0)


def _normal_cdf(t: np.ndarray) -> np.ndarray:
    return np.array([_N01.cdf(float(v)) for v in t])


def _uniform_cdf(t: np.ndarray) -> np.ndarray:
    return np.clip((t + 1.0) / 2.0, 0.0, 1.0)


CDFS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "uniform": _uniform_cdf,
    "normal": _normal_cdf,
    "pareto": _pareto_cdf,
    "paretonormal": _paretonormal_cdf,
}


def standardized(dist: str, correlation: float, n: int, seed: int) -> np.ndarray:
    spec = NetemSpec(
        delay_ns=MEAN, jitter_ns=JITTER, distribution=dist, delay_correlation=correlation
    )  # type: ignore[arg-type]
    return (delays(spec, n, seed) - MEAN) / JITTER


@pytest.mark.parametrize("dist", list(CDFS))
def test_delay_distribution_matches_tc_shape(dist: str) -> None:
    n = 20_000
    t = standardized(dist, 0.0, n, seed=11)
    assert ks_statistic(t, CDFS[dist]) < ks_critical(n)


@pytest.mark.parametrize(
    ("dist", "wrong"),
    [("uniform", "normal"), ("pareto", "paretonormal"), ("normal", "paretonormal")],
)
def test_ks_check_has_power(dist: str, wrong: str) -> None:
    n = 20_000
    t = standardized(dist, 0.0, n, seed=12)
    assert ks_statistic(t, CDFS[wrong]) > 3 * ks_critical(n)


@pytest.mark.parametrize("dist", list(CDFS))
def test_correlated_delays_keep_shape_variance_and_correlation(dist: str) -> None:
    n = 60_000
    plain = standardized(dist, 0.0, n, seed=13)
    corr = standardized(dist, 0.5, n, seed=14)
    assert lag1(corr) == pytest.approx(0.5, abs=0.03)
    assert abs(lag1(plain)) < 0.02
    assert corr.var() == pytest.approx(plain.var(), rel=0.08)  # tc would shrink it
    # The marginal law is unchanged (KS with a wider bound: correlated samples are fewer in effect).
    assert ks_statistic(corr, CDFS[dist]) < 2 * ks_critical(n)


def test_variance_matches_theory() -> None:
    n = 60_000
    assert standardized("uniform", 0.9, n, seed=15).var() == pytest.approx(1 / 3, rel=0.08)
    assert standardized("normal", 0.9, n, seed=16).var() == pytest.approx(1.0, rel=0.08)


def test_strong_correlation_is_observed() -> None:
    t = standardized("uniform", 0.95, 40_000, seed=17)
    assert lag1(t) == pytest.approx(0.95, abs=0.02)
