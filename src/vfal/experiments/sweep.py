"""``vfal bench sweep``: chosen methods as a function of one scenario field.

    vfal bench sweep --scenario 1d --param vision.calibration_error_mm --values 0,0.5,1,2 \\
        --method vision --method vfal --trials 100 --workers 2 --out DIR

For each value the base scenario gets that field (validated by the schema, so a bad field or
value is refused before any trial, naming both) and a name of its own, ``BASE@FIELD=VALUE``,
written to ``DIR/scenarios/``; every method runs seeds 0..N-1 on every variant, as one
resumable sweep (the same runner as ``vfal bench``). Each results line carries
``sweep: {param, value}``. ``DIR/report.md`` has one table (success with its Wilson interval
and wrench MSE per method and value), a plot (``DIR/plots/sweep.png``: success against the
value, a Wilson band per method) and, per claim of the paper that the swept cells can decide,
the values at which it holds (the paired rules of :mod:`vfal.experiments.claims`, with the
variant standing in for the base scenario).
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from vfal.experiments.results import RESULTS_FILE, read_rows
from vfal.experiments.stats import cell_stats
from vfal.experiments.tables import Cell, TableDef, TableKind
from vfal.scenario import Scenario, ScenarioError, load_scenario, scenario_from_dict

SWEEP_TABLE = "sweep"
SCENARIOS_DIR = "scenarios"


class SweepError(ValueError):
    """Bad sweep input, before any trial runs."""


def parse_values(text: str) -> list[Any]:
    """``0,0.5,1`` -> [0, 0.5, 1]: each entry read as YAML (numbers, true/false, null)."""
    items = [t.strip() for t in text.split(",")]
    if not text.strip() or any(not t for t in items):
        raise SweepError(f"--values: {text!r} must be a comma-separated list of values")
    out = []
    for t in items:
        try:
            out.append(yaml.safe_load(t))
        except yaml.YAMLError:
            raise SweepError(f"--values: {t!r} is not a value") from None
    if len({repr(v) for v in out}) != len(out):
        raise SweepError(f"--values: {text!r} repeats a value")
    return out


def variant(base: Scenario, param: str, value: Any) -> Scenario:
    """``base`` with the dotted field ``param`` set to ``value``, named ``BASE@PARAM=VALUE``."""
    data = base.model_dump(mode="json")
    keys = param.split(".")
    node: Any = data
    for i, k in enumerate(keys):
        if not isinstance(node, dict) or k not in node:
            where = ".".join(keys[:i]) or "the scenario"
            allowed = sorted(node) if isinstance(node, dict) else []
            raise SweepError(f"--param: {param!r}: {where} has no field {k!r} (fields: {allowed})")
        if i == len(keys) - 1:
            node[k] = value
        else:
            node = node[k]
    data["name"] = f"{base.name}@{param}={value}"
    try:
        return scenario_from_dict(data, f"'{base.name}' with {param} = {value!r}")
    except ScenarioError as err:
        raise SweepError(str(err)) from None


def _file_name(param: str, value: Any) -> str:
    return re.sub(r"[^A-Za-z0-9_.=-]+", "_", f"{param}={value}") + ".yaml"


def sweep_tables(
    base_ref: str, param: str, values: Sequence[Any], methods: Sequence[str], out_dir: Path
) -> tuple[list[TableDef], dict[str, dict[str, Any]]]:
    """The sweep as one table, its variant scenarios written to ``out_dir/scenarios``, and the
    ``sweep`` field of each variant's results lines (by scenario name)."""
    from vfal.control import method_problem

    if not methods:
        raise SweepError("a sweep needs at least one --method")
    for m in methods:
        if (problem := method_problem(m)) is not None:
            raise SweepError(problem)
    try:
        base = load_scenario(base_ref)
    except ScenarioError as err:
        raise SweepError(str(err)) from None
    folder = out_dir / SCENARIOS_DIR
    folder.mkdir(parents=True, exist_ok=True)
    cells, fields = [], {}
    for v in values:
        scn = variant(base, param, v)
        path = folder / _file_name(param, v)
        path.write_text(yaml.safe_dump(scn.model_dump(mode="json"), sort_keys=False))
        fields[scn.name] = {"sweep": {"param": param, "value": v, "base": base.name}}
        cells += [Cell(m, str(path), label=f"{m} @ {v}") for m in methods]
    table = TableDef(
        SWEEP_TABLE,
        f"{', '.join(methods)} on {base.name} against {param}",
        TableKind.SUCCESS,
        tuple(cells),
        note=f"Every method on {base.name} with `{param}` set to each value (seeds paired).",
    )
    return [table], fields


def _fmt_rate(k: int, n: int, ci: Any) -> str:
    if not n or ci is None:
        return "-"
    return f"{100 * k / n:.0f}% [{100 * ci.low:.0f}, {100 * ci.high:.0f}]"


def write_sweep_report(out_dir: Path, plots: bool = True) -> Path:
    """``out_dir/report.md`` of a sweep, from its results lines."""
    from vfal.experiments.claims import evaluate_claims
    from vfal.experiments.environment import environment_md

    rows = [r for r in read_rows(out_dir / RESULTS_FILE) if r.get("sweep")]
    if not rows:
        raise SweepError(f"'{out_dir}' holds no sweep results")
    param = rows[0]["sweep"]["param"]
    base = rows[0]["sweep"]["base"]
    values: list[Any] = []
    methods: list[str] = []
    for r in rows:
        if r["sweep"]["value"] not in values:
            values.append(r["sweep"]["value"])
        if r["method"] not in methods:
            methods.append(r["method"])
    order = sorted(
        values,
        key=lambda v: (not isinstance(v, int | float), v if isinstance(v, int | float) else str(v)),
    )

    def cell(m: str, v: Any) -> list[dict[str, Any]]:
        return [r for r in rows if r["method"] == m and r["sweep"]["value"] == v]

    md = [
        f"# Sweep: {param} on {base}",
        "",
        f"Results: `{RESULTS_FILE}`, {len(rows)} lines; every method meets the same seeds at "
        "every value. Success with its Wilson 95% interval, then the wrench MSE of the "
        "successful trials [N^2].",
        "",
        "| method | " + " | ".join(f"{param} = {v}" for v in order) + " |",
        "|---" * (len(order) + 1) + "|",
    ]
    for m in methods:
        parts = []
        for v in order:
            st = cell_stats(cell(m, v))
            mse = "-" if st.wrench.mean is None else f"{st.wrench.mean:.3g}"
            parts.append(f"{_fmt_rate(st.success.k, st.success.n, st.success.ci)}; {mse}")
        md.append(f"| {m} | " + " | ".join(parts) + " |")
    md += ["", "## The paper's claims over the swept value", ""]
    md += [
        f"Each value's lines stand in for the `{base}` cells the claims name (the paired rules "
        "of the full report); a claim that needs a cell outside the sweep stays inconclusive.",
        "",
        "| claim | " + " | ".join(str(v) for v in order) + " | holds at |",
        "|---" * (len(order) + 2) + "|",
    ]
    verdicts: dict[str, list[str]] = {}
    for v in order:
        as_base = [{**r, "scenario": base} for r in rows if r["sweep"]["value"] == v]
        for c in evaluate_claims(as_base):
            verdicts.setdefault(c.claim_id, []).append(str(c.verdict))
    for cid, vs in verdicts.items():
        holds = [str(v) for v, x in zip(order, vs, strict=True) if x == "holds"]
        md.append(f"| {cid} | " + " | ".join(vs) + f" | {', '.join(holds) or '-'} |")
    md.append("")
    md += environment_md(rows)
    if plots:
        path = _plot(out_dir / "plots" / "sweep.png", param, order, methods, cell)
        md += ["## Figure", "", f"![sweep]({path.relative_to(out_dir).as_posix()})", ""]
    report = out_dir / "report.md"
    report.write_text("\n".join(md))
    return report


def _plot(path: Path, param: str, order: list[Any], methods: list[str], cell: Any) -> Path:
    from vfal.experiments.plots import _figure, _save

    numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in order)
    x = np.array(order, dtype=float) if numeric else np.arange(len(order), dtype=float)
    fig, ax = _figure()
    a = ax[0, 0]
    for i, m in enumerate(methods):
        k, lo, hi = [], [], []
        for v in order:
            st = cell_stats(cell(m, v))
            r = st.success
            k.append(r.value if r.value is not None else math.nan)
            lo.append(r.ci.low if r.ci else math.nan)
            hi.append(r.ci.high if r.ci else math.nan)
        a.plot(x, k, marker="o", color=f"C{i}", label=m)
        a.fill_between(x, lo, hi, color=f"C{i}", alpha=0.2)
    if not numeric:
        a.set_xticks(x, [str(v) for v in order])
    a.set_ylim(-0.05, 1.05)
    a.set_xlabel(param)
    a.set_ylabel("success rate (Wilson 95% band)")
    a.grid(alpha=0.3)
    a.legend(fontsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    return _save(fig, path)
