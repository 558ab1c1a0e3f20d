"""``DIR/report.md``: each table that ran beside the paper's, each claim C1-C11 decided with
its evidence, and the figures (``DIR/plots/*.png``).

Columns follow the paper's metrics (:mod:`vfal.experiments.stats`): success = inserted /
approached with its Wilson 95% interval and n; MSE as mean +- std over the successful trials
(n of them); approach-stage failures and crashed trials in their own columns.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from vfal.experiments.claims import DECISION_RULES, Verdict, evaluate_claims
from vfal.experiments.environment import environment_md
from vfal.experiments.paper import paper_entry
from vfal.experiments.recording import Recording, load_recording
from vfal.experiments.results import RESULTS_FILE, iter_cell_rows, read_rows
from vfal.experiments.runner import (
    RECORDINGS_DIR,
    TrialSpec,
    effective_lambda,
    recording_name,
    run_spec,
)
from vfal.experiments.stats import CellStats, Rate, Spread, cell_stats
from vfal.experiments.tables import LAMBDAS, TABLES, Cell, TableDef, TableKind

REPORT_FILE = "report.md"
PLOTS_DIR = "plots"
FIXED_RECORDING = ("vfal", "fixed", 0)
"""The fixed-base insertion of the force graph: method, scenario, seed."""


def _pct(x: float | None) -> str:
    return "n/a" if x is None else f"{100 * x:.0f}%"


def _rate(r: Rate) -> str:
    if r.n == 0:
        return "n/a (n=0)"
    assert r.ci is not None
    return f"{_pct(r.value)} [{_pct(r.ci.low)}, {_pct(r.ci.high)}] (n={r.n})"


def _num(x: float) -> str:
    """Two decimals, or three significant digits below 1 (torque MSEs are ~0.01-0.1)."""
    return f"{x:.2f}" if abs(x) >= 1.0 or x == 0.0 else f"{x:.3g}"


def _spread(s: Spread) -> str:
    if s.mean is None:
        return "N/A"
    std = "N/A" if s.std is None else _num(s.std)
    return f"{_num(s.mean)} (±{std}, n={s.n})"


def _paper_num(v: Any, std: Any = None, pct: bool = False) -> str:
    if v is None:
        return "N/A"
    if pct:
        return _pct(float(v))
    return f"{float(v):.2f}" + ("" if std is None else f" (±{float(std):.2f})")


def _failures(s: CellStats) -> str:
    return ", ".join(f"{k} {v}" for k, v in s.failures.items()) or "-"


def _cell_rows(rows: list[dict[str, Any]], table: str, c: Cell) -> list[dict[str, Any]]:
    lam = effective_lambda(c.method, c.lambda_reg)
    mine = [r for r in rows if r["table"] == table]
    from vfal.scenario import load_scenario

    return list(iter_cell_rows(mine, c.method, load_scenario(c.scenario).name, lam))


def _table_md(t: TableDef, rows: list[dict[str, Any]]) -> list[str]:
    out = [f"## {t.title} (`{t.name}`)", ""]
    if t.note:
        out += [t.note, ""]
    if t.kind is TableKind.FORCE_TORQUE:
        out += [
            "| method | scenario | force MSE [N^2] | paper | torque MSE [(N m)^2], about the "
            "sensor's origin | paper "
            "| wrench MSE | paper |",
            "|---|---|---|---|---|---|---|---|",
        ]
    elif t.kind is TableKind.FULL_SYSTEM:
        out += [
            "| method | scenario | approaching | paper | insertion | paper | overall (95% CI) "
            "| paper | crashed |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
    else:
        out += [
            "| method | scenario | success (95% CI, n = approached) | paper | wrench MSE [N^2] "
            "(±std, n = successes) | paper | approach failures | crashed | failure reasons |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
    for c in t.cells:
        cr = _cell_rows(rows, t.name, c)
        p = paper_entry(c.paper) or {}
        if not cr:
            out.append(f"| {c.row_label} | {c.scenario} | not run |" + " |" * 6)
            continue
        s = cell_stats(cr)
        if t.kind is TableKind.FORCE_TORQUE:
            out.append(
                f"| {c.row_label} | {c.scenario} | {_spread(s.force)} | "
                f"{_paper_num(p.get('force'), p.get('force_std'))} | {_spread(s.torque)} | "
                f"{_paper_num(p.get('torque'), p.get('torque_std'))} | {_spread(s.wrench)} | "
                f"{_paper_num(p.get('wrench'), p.get('wrench_std'))} |"
            )
        elif t.kind is TableKind.FULL_SYSTEM:
            out.append(
                f"| {c.row_label} | {c.scenario} | {s.approach.k}/{s.approach.n} | "
                f"{p.get('approaching', 'N/A')} | {s.success.k}/{s.success.n} | "
                f"{p.get('insertion', 'N/A')} | {s.overall.k}/{s.overall.n} "
                f"{_rate(s.overall)} | {p.get('overall', 'N/A')} | {s.crashed} |"
            )
        else:
            paper_rate = _paper_num(p.get("success"), pct=True) if p else "-"
            paper_mse = _paper_num(p.get("wrench_mse"), p.get("std")) if p else "-"
            out.append(
                f"| {c.row_label} | {c.scenario} | {_rate(s.success)} | {paper_rate} | "
                f"{_spread(s.wrench)} | {paper_mse} | {s.approach.n - s.approach.k} | "
                f"{s.crashed} | {_failures(s)} |"
            )
    return [*out, ""]


def _claims_md(rows: list[dict[str, Any]]) -> list[str]:
    out = ["## The paper's claims", "", "Decision rules:", "", DECISION_RULES, ""]
    results = evaluate_claims(rows)
    out += ["| claim | verdict | the paper says |", "|---|---|---|"]
    out += [f"| {c.claim_id} | **{c.verdict.value}** | {c.statement} |" for c in results]
    out.append("")
    for c in results:
        out += [f"### {c.claim_id}: {c.verdict.value}", "", f"_{c.statement}_", ""]
        out += [f"Rule: {c.rule}.", ""]
        out += [f"- {e.verdict.value}: {e.text}" for e in c.evidence]
        out.append("")
    counts = {v: sum(c.verdict is v for c in results) for v in Verdict if v is not Verdict.NA}
    out.insert(2, "Summary: " + ", ".join(f"{v.value} {n}" for v, n in counts.items()) + ".")
    out.insert(3, "")
    return out


def _recordings(out_dir: Path) -> dict[str, Recording]:
    d = out_dir / RECORDINGS_DIR
    return {p.stem: load_recording(p) for p in sorted(d.glob("*.npz"))} if d.is_dir() else {}


def ensure_fixed_recording(out_dir: Path) -> Path:
    """Runs and records the fixed-base vfal insertion of the force graph, unless present."""
    method, scenario, seed = FIXED_RECORDING
    lam = effective_lambda(method, None)
    path = out_dir / RECORDINGS_DIR / recording_name(method, scenario, lam, seed)
    if not path.exists():
        run_spec(TrialSpec(method, scenario, scenario, seed, None, lam, None, str(path)))
    return path


def make_plots(out_dir: Path, rows: list[dict[str, Any]], fixed: bool = True) -> list[Path]:
    """The figures the results and recordings allow; returns their paths."""
    from vfal.experiments import plots

    pdir = out_dir / PLOTS_DIR
    made = []
    if fixed:
        rec = load_recording(ensure_fixed_recording(out_dir))
        made.append(plots.plot_fin_peaks(rec, pdir / "force_torque_fixed.png"))
    for table in ("full_system", "main"):
        t = TABLES[table]
        cells = [c for c in t.cells if c.scenario == "3d"]
        flows = {c.row_label: _cell_rows(rows, table, c) for c in cells}
        if any(flows.values()):
            stats = {k: cell_stats(v) for k, v in flows.items() if v}
            made.append(plots.plot_flow(stats, pdir / "flow_3d.png"))
            break
    recs = _recordings(out_dir)
    by_scenario: dict[str, dict[str, Recording]] = {}
    for rec in recs.values():
        m = rec.meta
        if m.get("scenario") == "fixed" or m.get("seed") != 0:
            continue
        lam = m.get("result", {}).get("lambda")
        label = m["method"] + ("" if lam in (None, 0.0, 0.1) else f" (lambda={lam:g})")
        by_scenario.setdefault(str(m["scenario"]), {})[label] = rec
    for scn, group in sorted(by_scenario.items()):
        made.append(plots.plot_tracking(group, pdir / f"tracking_{scn}.png"))
    curves: dict[str, list[tuple[float, Rate]]] = {}
    adaptive: dict[str, Rate] = {}
    for scn in sorted({r["scenario"] for r in rows}):
        for lam in LAMBDAS:
            cr = list(iter_cell_rows(rows, "vfal", scn, lam))
            if cr:
                curves.setdefault(scn, []).append((lam, cell_stats(cr).success))
        ad = list(
            iter_cell_rows(rows, "vfal_adaptive", scn, effective_lambda("vfal_adaptive", None))
        )
        if ad:
            adaptive[scn] = cell_stats(ad).success
    if any(len(v) > 1 for v in curves.values()):
        made.append(plots.plot_lambda(curves, adaptive, pdir / "success_vs_lambda.png"))
    return made


def write_report(
    out_dir: Path, tables: Sequence[TableDef] | None = None, plots: bool = True
) -> Path:
    """Writes ``out_dir/report.md`` from ``out_dir/results.jsonl``.

    Args:
        out_dir: A sweep's folder.
        tables: The tables to show (default: every registered table with results).
        plots: Draw the figures (the fixed-base one runs one recorded trial if missing).
    """
    rows = read_rows(out_dir / RESULTS_FILE)
    present = {r["table"] for r in rows}
    if tables is None:
        tables = [t for t in TABLES.values() if t.name in present]
    n_seeds = len({r["seed"] for r in rows})
    crashed = sum(bool(r.get("crashed")) for r in rows)
    estimators = sorted({str(r.get("estimator") or "scenario default") for r in rows})
    md = [
        "# VFAL benchmark report",
        "",
        f"Results: `{RESULTS_FILE}`, {len(rows)} lines, seeds 0..{n_seeds - 1} per cell "
        f"(paired: every method meets the same worlds), {crashed} crashed, vision estimator: "
        f"{', '.join(estimators)}. The paper's numbers are from the real cell with 10 trials "
        "per method that reached insertion.",
        "",
    ]
    for t in tables:
        md += _table_md(t, rows)
    md += _claims_md(rows)
    md += environment_md(rows)
    if plots and rows:
        md += ["## Figures", ""]
        for p in make_plots(out_dir, rows):
            md += [f"![{p.stem}]({p.relative_to(out_dir).as_posix()})", ""]
    path = out_dir / REPORT_FILE
    path.write_text("\n".join(md))
    return path
