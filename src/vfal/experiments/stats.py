"""The paper's metrics over a cell's trials (shared/reference/method_notes.md, Metrics).

- Success rate: insertions that succeeded over the trials that reached the insertion stage
  (approach-stage failures are counted apart, as the paper does), with a Wilson 95% interval.
- Overall rate (full-system table): successes over all trials, also with its interval.
- Wrench, force and torque MSE: mean and sample std (ddof=1, undefined for one trial, the
  paper's N/A) of the per-trial values over the successful trials only, with a normal 95%
  interval of the mean (mean +- z * std / sqrt(n)).
- Crashed trials (an exception in the trial) are infrastructure failures: counted and shown,
  but in no rate.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, NamedTuple

Z_95 = 1.959963984540054
"""Two-sided 95% standard-normal quantile."""


class Interval(NamedTuple):
    low: float
    high: float

    def disjoint_above(self, other: Interval) -> bool:
        """This interval lies wholly above ``other``."""
        return self.low > other.high


def wilson_interval(successes: int, n: int, z: float = Z_95) -> Interval | None:
    """Wilson score interval for a binomial proportion (None when n = 0).

    p_hat = k/n; centre = (p_hat + z^2/2n) / (1 + z^2/n);
    half = z / (1 + z^2/n) * sqrt(p_hat (1 - p_hat) / n + z^2 / 4n^2).
    """
    if n < 0 or not 0 <= successes <= n:
        raise ValueError(f"need 0 <= successes <= n, got successes={successes}, n={n}")
    if n == 0:
        return None
    p = successes / n
    z2 = z * z
    denom = 1.0 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    # The interval contains p_hat exactly; at k = 0 (k = n) rounding can put the computed end
    # a few ulps past it, which downstream error bars read as a negative length.
    return Interval(min(p, max(0.0, centre - half)), max(p, min(1.0, centre + half)))


class Spread(NamedTuple):
    """Mean and sample std of one MSE over the successful trials."""

    n: int
    mean: float | None
    std: float | None
    ci: Interval | None
    """Normal 95% interval of the mean; None for fewer than two trials."""


def spread(values: Iterable[float]) -> Spread:
    v = [float(x) for x in values]
    n = len(v)
    if n == 0:
        return Spread(0, None, None, None)
    mean = sum(v) / n
    if n < 2:
        return Spread(1, mean, None, None)
    std = math.sqrt(sum((x - mean) ** 2 for x in v) / (n - 1))
    half = Z_95 * std / math.sqrt(n)
    return Spread(n, mean, std, Interval(mean - half, mean + half))


class Rate(NamedTuple):
    k: int
    n: int
    ci: Interval | None

    @property
    def value(self) -> float | None:
        return self.k / self.n if self.n else None


def rate(k: int, n: int) -> Rate:
    return Rate(k, n, wilson_interval(k, n))


class CellStats(NamedTuple):
    """A cell's metrics.

    Attributes:
        trials: Results lines (crashes included).
        crashed: Trials that raised.
        approach: Approached / trials that ran (the full-system "Approaching" column).
        success: Inserted / approached (the paper's success rate).
        overall: Inserted / trials that ran (the full-system "Overall" column).
        wrench, force, torque: MSE over the successful trials [N^2], [N^2], [(N m)^2].
        failures: Failure reasons and their counts.
    """

    trials: int
    crashed: int
    approach: Rate
    success: Rate
    overall: Rate
    wrench: Spread
    force: Spread
    torque: Spread
    failures: dict[str, int]


def cell_stats(rows: Iterable[Mapping[str, Any]]) -> CellStats:
    """Aggregates results lines of one cell (one per seed)."""
    rows = list(rows)
    ran = [r for r in rows if not r.get("crashed")]
    approached = [r for r in ran if r["approached"]]
    ok = [r for r in approached if r["success"]]
    failures: dict[str, int] = {}
    for r in rows:
        if not r["success"]:
            why = str(r.get("failure_reason") or "unknown")
            key = why.split(":", 1)[0] if why.startswith("crash") else why
            failures[key] = failures.get(key, 0) + 1
    return CellStats(
        trials=len(rows),
        crashed=len(rows) - len(ran),
        approach=rate(len(approached), len(ran)),
        success=rate(len(ok), len(approached)),
        overall=rate(len(ok), len(ran)),
        wrench=spread(r["wrench_mse"] for r in ok if r["wrench_mse"] is not None),
        force=spread(r["force_mse"] for r in ok if r["force_mse"] is not None),
        torque=spread(r["torque_mse"] for r in ok if r["torque_mse"] is not None),
        failures=dict(sorted(failures.items())),
    )


# -- paired statistics: every method of a table meets the same worlds (seed k of a scenario) --

BOOTSTRAP_RESAMPLES = 9999
BOOTSTRAP_SEED = 0
"""Resamples and generator seed of the paired bootstraps (fixed: a report is reproducible)."""
EQUIVALENCE_MARGIN = 0.10
"""Margin of the equivalence test of two success rates (C9, "performs like"): the two methods
are judged alike when the 90% interval of the paired difference lies within +-10 points (a
two one-sided tests procedure at 5% each; 10 points is a tenth of the scale, the difference
the paper's own 10-trial rates could hardly resolve)."""


class McNemar(NamedTuple):
    """Exact McNemar test of two paired success indicators.

    Attributes:
        n: Pairs (seeds in both cells).
        a_only: Pairs where only A succeeded.
        b_only: Pairs where only B succeeded.
        p_value: Two-sided exact p: 2 P(X <= min(a_only, b_only)), X ~ Bin(a_only + b_only,
            1/2), capped at 1 (1 when there is no discordant pair).
    """

    n: int
    a_only: int
    b_only: int
    p_value: float


def mcnemar_exact(a: Sequence[bool], b: Sequence[bool]) -> McNemar:
    """The exact (binomial) McNemar test of paired outcomes ``a[i]``, ``b[i]``."""
    from scipy.stats import binomtest

    if len(a) != len(b):
        raise ValueError(f"paired outcomes need equal lengths, got {len(a)} and {len(b)}")
    a_only = sum(1 for x, y in zip(a, b, strict=True) if x and not y)
    b_only = sum(1 for x, y in zip(a, b, strict=True) if y and not x)
    d = a_only + b_only
    p = 1.0 if d == 0 else float(binomtest(a_only, d, 0.5).pvalue)
    return McNemar(len(a), a_only, b_only, min(1.0, p))


class PairedDiff(NamedTuple):
    """Mean of the paired differences a - b with its bootstrap interval.

    Attributes:
        n: Pairs.
        mean: Mean difference (None without a pair).
        ci: Bootstrap interval of the mean (BCa; None below two pairs).
        p_value: Two-sided bootstrap p of "mean difference 0": twice the smaller fraction of
            resampled means on either side of 0, with the (k + 1) / (B + 1) correction.
    """

    n: int
    mean: float | None
    ci: Interval | None
    p_value: float | None


def paired_bootstrap(
    a: Sequence[float],
    b: Sequence[float],
    *,
    confidence: float = 0.95,
    n_resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> PairedDiff:
    """The paired bootstrap of mean(a - b) (pairs resampled together, scipy's BCa)."""
    import numpy as np
    from scipy.stats import bootstrap

    if len(a) != len(b):
        raise ValueError(f"paired values need equal lengths, got {len(a)} and {len(b)}")
    d = np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64)
    n = int(d.size)
    if n == 0:
        return PairedDiff(0, None, None, None)
    mean = float(d.mean())
    if n < 2:
        return PairedDiff(n, mean, None, None)
    if np.all(d == d[0]):  # no spread: every resample has the same mean
        return PairedDiff(n, mean, Interval(mean, mean), 1.0 if mean == 0 else 0.0)
    res = bootstrap(
        (d,),
        np.mean,
        confidence_level=confidence,
        n_resamples=n_resamples,
        method="BCa",
        random_state=np.random.default_rng(seed),
    )
    boot = res.bootstrap_distribution
    below = (int(np.count_nonzero(boot <= 0.0)) + 1) / (n_resamples + 1)
    above = (int(np.count_nonzero(boot >= 0.0)) + 1) / (n_resamples + 1)
    ci = Interval(float(res.confidence_interval.low), float(res.confidence_interval.high))
    return PairedDiff(n, mean, ci, min(1.0, 2.0 * min(below, above)))
