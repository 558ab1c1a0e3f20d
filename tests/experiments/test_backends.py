"""Real trials through the sweep: the same results on the local pool, in-process and on Ray,
and recordings that round-trip and agree with the results line."""

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from vfal.cli import app
from vfal.experiments import load_recording, read_rows, resolve_tables, run_sweep
from vfal.experiments.recording import STAGE_NAMES, rerun_available, save_rrd

# Wall-clock fields differ run to run; everything else is fixed by the seed.
VOLATILE = {"wall_s", "traceback"}


def _tables() -> Any:
    # Two trials of a fast method on the fixed base (about 2 s each).
    return resolve_tables(["main"], scenario_file="fixed", methods=["admittance"])


def _stable(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    out = [{k: v for k, v in r.items() if k not in VOLATILE} for r in rows]
    return sorted(out, key=lambda r: (r["table"], r["method"], r["seed"]))


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("local")
    s = run_sweep(_tables(), 2, out, workers=2, record_seeds=1)
    assert s.ran == 2 and s.crashed == 0
    return out


def test_in_process_and_pool_give_identical_results(local_sweep: Path, tmp_path: Path) -> None:
    run_sweep(_tables(), 2, tmp_path, workers=1)
    a = _stable(read_rows(local_sweep / "results.jsonl"))
    b = _stable(read_rows(tmp_path / "results.jsonl"))
    assert a == b  # exact: same seed, same floating-point operations, same process layout


# Slow: starting a local Ray and its workers takes 30-90 s on a 2-core machine.
@pytest.mark.slow
def test_ray_gives_identical_results(local_sweep: Path, tmp_path: Path) -> None:
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        s = run_sweep(_tables(), 2, tmp_path, backend="ray")
    finally:
        ray.shutdown()
    assert s.ran == 2
    assert _stable(read_rows(tmp_path / "results.jsonl")) == _stable(
        read_rows(local_sweep / "results.jsonl")
    )


def test_recording_round_trip_agrees_with_the_results_line(local_sweep: Path) -> None:
    files = sorted((local_sweep / "recordings").glob("*.npz"))
    assert [f.name for f in files] == ["fixed_admittance_lam0_seed0.npz"]
    rec = load_recording(files[0])
    line = next(r for r in read_rows(local_sweep / "results.jsonl") if r["seed"] == 0)
    assert rec.meta["result"]["wrench_mse"] == line["wrench_mse"]
    n = rec.n_cycles
    for col, shape in [
        ("tool_pos_m", (n, 3)),
        ("tool_quat_wxyz", (n, 4)),
        ("cmd_twist", (n, 6)),
        ("wrench_raw", (n, 6)),
        ("wrench_avg", (n, 6)),
        ("est_pos_m", (n, 3)),
        ("est_age_s", (n,)),
        ("hole_pos_m", (n, 3)),
    ]:
        assert rec[col].shape == shape, col
    assert rec["fins_through"].shape[0] == n and rec["fins_through"].dtype == bool
    assert np.all(np.diff(rec["time_s"]) > 0)
    # The metric recomputed from the recording: contact-stage cycles with a wrench. Same
    # numbers summed in the same order, so only the last bits may differ.
    contact = np.isin(rec["stage"], [STAGE_NAMES.index("contact"), STAGE_NAMES.index("insert")])
    w = rec["wrench_avg"][contact]
    w = w[np.all(np.isfinite(w), axis=1)]
    assert len(w) == line["contact_cycles"]
    assert np.mean(w[:, 0] ** 2 + w[:, 1] ** 2) == pytest.approx(line["force_mse"], rel=1e-12)
    names = [e[1] for e in rec.events()]
    assert names.count("fin_peak") == line["fin_peaks"] and names[-1] == "end"
    ages = rec["est_age_s"][np.isfinite(rec["est_age_s"])]
    assert len(ages) and np.all(ages >= 0)
    # Raw samples: 250 Hz into 125 Hz cycles, so two per cycle once the tee is in.
    assert np.median(rec["n_raw_samples"][1:]) == 2


def test_view_prints_a_summary_and_exports_rerun(local_sweep: Path, tmp_path: Path) -> None:
    f = local_sweep / "recordings" / "fixed_admittance_lam0_seed0.npz"
    r = CliRunner().invoke(app, ["view", str(f), "--json"])
    assert r.exit_code == 0, r.output
    assert '"cycles"' in r.stdout and '"fin_peak"' in r.stdout
    if rerun_available():
        out = save_rrd(load_recording(f), tmp_path / "t.rrd")
        assert out.stat().st_size > 1000


def test_view_refuses_a_missing_file(tmp_path: Path) -> None:
    r = CliRunner().invoke(app, ["view", str(tmp_path / "none.npz")])
    assert r.exit_code == 2 and "no such recording" in r.output
