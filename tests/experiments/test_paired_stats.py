"""The paired tests the claims use: exact McNemar, the paired bootstrap, and the claims'
paired rules on constructed results."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vfal.experiments.claims import Evidence, Ref, Verdict, beats, like, lower
from vfal.experiments.stats import mcnemar_exact, paired_bootstrap


def test_mcnemar_exact_is_the_binomial_tail() -> None:
    # 8 seeds only A, 2 only B: p = 2 P(X <= 2), X ~ Bin(10, 1/2) = 2 (1 + 10 + 45) / 1024.
    a = [True] * 8 + [False] * 2 + [True] * 5 + [False] * 5
    b = [False] * 8 + [True] * 2 + [True] * 5 + [False] * 5
    m = mcnemar_exact(a, b)
    assert (m.n, m.a_only, m.b_only) == (20, 8, 2)
    assert m.p_value == pytest.approx(2 * (1 + 10 + 45) / 1024, rel=1e-12)
    # Concordant pairs carry no information: none discordant -> p = 1.
    assert mcnemar_exact([True, False], [True, False]).p_value == 1.0
    with pytest.raises(ValueError, match="equal lengths"):
        mcnemar_exact([True], [True, False])


@settings(max_examples=30, deadline=None)
@given(st.lists(st.tuples(st.booleans(), st.booleans()), min_size=1, max_size=40))
def test_mcnemar_is_symmetric_and_a_probability(pairs: list[tuple[bool, bool]]) -> None:
    a, b = [x for x, _ in pairs], [y for _, y in pairs]
    m, r = mcnemar_exact(a, b), mcnemar_exact(b, a)
    assert m.p_value == r.p_value and (m.a_only, m.b_only) == (r.b_only, r.a_only)
    assert 0.0 < m.p_value <= 1.0


def test_paired_bootstrap_finds_a_shift_that_unpaired_intervals_miss() -> None:
    """Per-seed difficulty varies far more than the methods differ: B = A + 0.1 on every seed
    plus small noise. The paired interval excludes 0; the two means' own intervals overlap."""
    rng = np.random.default_rng(3)
    difficulty = rng.lognormal(0.0, 1.0, 100)
    a = difficulty
    b = difficulty + 0.1 + rng.normal(0.0, 0.02, 100)
    d = paired_bootstrap(a.tolist(), b.tolist())
    assert d.ci is not None and d.mean is not None
    assert d.ci.high < 0 and d.mean == pytest.approx(-0.1, abs=0.01)
    assert d.p_value is not None and d.p_value <= 2 / 10000  # every resample below 0
    half = 1.96 * np.std(a, ddof=1) / math.sqrt(100)
    assert abs(a.mean() - b.mean()) < half  # the unpaired normal intervals overlap


def test_paired_bootstrap_is_deterministic_and_handles_degenerate_input() -> None:
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=30).tolist(), rng.normal(size=30).tolist()
    assert paired_bootstrap(x, y) == paired_bootstrap(x, y)
    assert paired_bootstrap([], []).mean is None
    one = paired_bootstrap([1.0], [0.5])
    assert one.mean == 0.5 and one.ci is None
    const = paired_bootstrap([2.0, 3.0], [1.0, 2.0])
    assert const.ci == (1.0, 1.0) and const.p_value == 0.0


def _rows(method: str, success: list[bool], mse: list[float] | None = None) -> list[dict]:
    return [
        {
            "table": "main", "method": method, "scenario": "3d", "seed": k, "lambda": 0.0,
            "approached": True, "success": ok, "crashed": False,
            "wrench_mse": (mse[k] if mse else 1.0) if ok else None,
            "force_mse": None, "torque_mse": None,
        }
        for k, ok in enumerate(success)
    ]  # fmt: skip


A, B = Ref("a", "3d", 0.0), Ref("b", "3d", 0.0)


def test_beats_pairs_the_seeds() -> None:
    # 30 seeds each; A succeeds on 0-19, B on 0-11: 8 seeds only A, none only B (p = 2^-7).
    ev = Evidence(_rows("a", [k < 20 for k in range(30)]) + _rows("b", [k < 12 for k in range(30)]))
    c = beats(ev, A, B)
    assert c.verdict is Verdict.HOLDS and "McNemar p = 0.0078" in c.text
    assert beats(ev, B, A).verdict is Verdict.FAILS


def test_like_needs_equivalence_not_overlap() -> None:
    # 100 seeds, 12 vs 25 successes, B's a superset: not alike (McNemar significant).
    ev = Evidence(
        _rows("a", [k < 12 for k in range(100)]) + _rows("b", [k < 25 for k in range(100)])
    )
    assert like(ev, A, B).verdict is Verdict.FAILS
    # Identical outcomes on every seed: alike within the margin.
    same = [k % 3 == 0 for k in range(100)]
    ev2 = Evidence(_rows("a", same) + _rows("b", same))
    assert like(ev2, A, B).verdict is Verdict.HOLDS


def test_lower_uses_the_seeds_where_both_succeeded() -> None:
    ok = [True] * 40
    mse_a = [1.0 + 0.01 * k for k in range(40)]
    mse_b = [m + 0.2 for m in mse_a]
    ev = Evidence(_rows("a", ok, mse_a) + _rows("b", ok, mse_b))
    c = lower(ev, A, B)
    assert c.verdict is Verdict.HOLDS and "40 seeds where both succeeded" in c.text
    assert lower(ev, B, A).verdict is Verdict.FAILS
