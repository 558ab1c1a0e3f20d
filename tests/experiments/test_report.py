"""The report from a small, made-up results file: tables beside the paper's, each claim
decided by its rule, the figures drawn."""

import json
from pathlib import Path
from typing import Any

from vfal.experiments.claims import Verdict, evaluate_claims
from vfal.experiments.report import make_plots, write_report
from vfal.experiments.runner import effective_lambda


def _rows(table: str, method: str, scenario: str, k: int, n: int, lam: float | None = None):
    lam_eff = effective_lambda(method, lam)
    out = []
    for seed in range(n):
        ok = seed < k
        out.append(
            {
                "table": table,
                "method": method,
                "scenario": scenario,
                "seed": seed,
                "lambda": lam_eff,
                "approached": True,
                "inserted": ok,
                "success": ok,
                "wrench_mse": 3.0 + seed if ok else 50.0,
                "force_mse": 2.0 + seed if ok else 40.0,
                "torque_mse": 1.0 if ok else 10.0,
                "duration_s": 5.0,
                "failure_reason": None if ok else "ejected",
                "recoveries": 0,
                "crashed": False,
                "estimator": None,
            }
        )
    return out


def _results(tmp_path: Path) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    # 1d: vfal and sync_vfal 20/20, vision 20/20 too (so C4 "force-only beat vision" fails).
    for m, k in [("vision", 20), ("admittance", 0), ("online_learning", 0)]:
        rows += _rows("main", m, "1d", k, 20)
    for m in ("sync_vfal", "vfal"):
        rows += _rows("main", m, "1d", 20, 20)
    # 3d: vfal 20/20 and sync 0/20, so C3 holds on both bases... but sync_vfal 1d is 20/20.
    for m, k in [("vision", 10), ("admittance", 0), ("online_learning", 0), ("sync_vfal", 0)]:
        rows += _rows("main", m, "3d", k, 20)
    rows += _rows("main", "vfal", "3d", 20, 20)
    for lam, k in [(1.0, 5), (0.01, 5)]:
        rows += _rows("lambda", "vfal", "3d", k, 20, lam)
    rows += [
        {**r, "table": "lambda"} for r in rows if r["method"] == "vfal" and r["scenario"] == "3d"
    ]
    rows += [
        {**r, "table": "full_system"}
        for r in rows
        if r["table"] == "main" and r["scenario"] == "3d"
    ]
    (tmp_path / "results.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    return rows


def test_claims_follow_their_rules(tmp_path: Path) -> None:
    verdicts = {c.claim_id: c.verdict for c in evaluate_claims(_results(tmp_path))}
    assert set(verdicts) == {f"C{i}" for i in range(1, 12)}
    # 1d vfal 20/20 vs sync_vfal 20/20: overlapping intervals -> C3 is inconclusive.
    assert verdicts["C3"] is Verdict.INCONCLUSIVE
    # 1d vision 20/20 above admittance 0/20 (disjoint): force-only do not beat vision.
    assert verdicts["C4"] is Verdict.FAILS
    # 3d vision 10/20 [30, 70]% vs 0/20 [0, 16]%: disjoint, vision above.
    assert verdicts["C5"] is Verdict.HOLDS
    # 3d lambda 0.1 20/20 [84, 100]% vs 5/20 [11, 47]% for 1 and 0.01; 0.01 5/20 vs 0/20
    # overlaps -> the last part is inconclusive, so C8 as a whole is.
    assert verdicts["C8"] is Verdict.INCONCLUSIVE
    # No high_frequency_controller or vfal_no_online_learning trials: not run.
    assert verdicts["C7"] is Verdict.INCONCLUSIVE and verdicts["C9"] is Verdict.INCONCLUSIVE
    # 3d overall: vfal 20/20 beats every other method (at most 10/20).
    assert verdicts["C11"] is Verdict.HOLDS


def test_report_shows_tables_beside_the_paper_and_every_claim(tmp_path: Path) -> None:
    _results(tmp_path)
    text = write_report(tmp_path, plots=False).read_text()
    assert "(`main`)" in text and "(`lambda`)" in text and "(`full_system`)" in text
    assert "| vfal | 3d | 100% [84%, 100%] (n=20) | 80% |" in text
    assert "9.22 (±5.23)" in text  # the paper's 3D VFAL wrench MSE beside ours
    assert "| vfal | 3d | 20/20 | 10/12 | 20/20 | 8/10 |" in text
    for i in range(1, 12):
        assert f"### C{i}: " in text
    assert "exact McNemar test" in text and "paired bootstrap" in text


def test_plots_are_drawn(tmp_path: Path) -> None:
    rows = _results(tmp_path)
    made = {p.name for p in make_plots(tmp_path, rows, fixed=False)}
    assert made == {"flow_3d.png", "success_vs_lambda.png"}
    for name in made:
        assert (tmp_path / "plots" / name).read_bytes()[:4] == b"\x89PNG"
