"""Benchmark sweeps: the trials of one or more tables, run on a local process pool or on Ray,
each result appended to ``DIR/results.jsonl`` as it finishes.

Paired trials: every cell runs seeds 0..N-1, and a seed fixes the world (base trajectory, nut,
noise), so every method meets the same N worlds. A trial that several tables share (the
same method, scenario, lambda and seed, e.g. ``vfal`` on ``3d`` in ``main`` and ``lambda``)
runs once and is written once per table. A restarted sweep skips the keys already written.
A trial that raises is written with ``failure_reason = "crash: <exception>"`` and
``crashed = true``, and the sweep goes on.
"""

from __future__ import annotations

import os
import traceback
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from vfal.experiments.environment import environment, mixed_environment
from vfal.experiments.results import RESULTS_FILE, Key, ResultsWriter, row_key
from vfal.experiments.tables import TableDef, get_table

THREAD_ENV = {
    "OPENBLAS_NUM_THREADS": "1",
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
}
"""One BLAS thread per worker: the trials are the parallelism, and oversubscribed BLAS pools
slow the 6x6 solves of every cycle."""

BACKENDS = ("local", "ray")
RECORDINGS_DIR = "recordings"


class BenchError(ValueError):
    """Bad input to a sweep, raised before any trial runs."""


@dataclass(frozen=True)
class TrialSpec:
    """One trial to run.

    Attributes:
        method: Method name.
        scenario_ref: A built-in scenario name or a scenario file path (what the worker loads).
        scenario: The scenario's name (the results line's ``scenario``).
        seed: Trial seed.
        lambda_reg: The lambda override passed to the method, None for the method's own.
        lambda_: The lambda the trial runs with (the results line's ``lambda``).
        estimator: Vision estimator override (None: the scenario's).
        record_path: Where to write the trial's recording (NPZ), None for none.
    """

    method: str
    scenario_ref: str
    scenario: str
    seed: int
    lambda_reg: float | None
    lambda_: float
    estimator: str | None = None
    record_path: str | None = None

    @property
    def trial_key(self) -> tuple[str, str, int, float]:
        return (self.method, self.scenario, self.seed, self.lambda_)


@dataclass
class PlannedTrial:
    spec: TrialSpec
    tables: list[str] = field(default_factory=list)


def run_spec(spec: TrialSpec) -> dict[str, Any]:
    """Runs one trial in the calling process; returns its results line (without ``table``)."""
    from vfal.runtime import run_trial
    from vfal.scenario import load_scenario

    recorder = None
    if spec.record_path is not None:
        from vfal.experiments.recording import TrialRecorder

        recorder = TrialRecorder(
            {"method": spec.method, "scenario": spec.scenario, "seed": spec.seed}
        )
    result = run_trial(
        load_scenario(spec.scenario_ref),
        spec.method,
        spec.seed,
        lambda_reg=spec.lambda_reg,
        estimator=spec.estimator,
        recorder=recorder,
    )
    line = result.to_json()
    if recorder is not None and spec.record_path is not None:
        recorder.meta["result"] = line
        recorder.save(Path(spec.record_path))
    return line


TrialFn = Callable[[TrialSpec], dict[str, Any]]


def safe_run(trial_fn: TrialFn, spec: TrialSpec) -> dict[str, Any]:
    """``trial_fn(spec)``, or a crash line carrying the exception when it raises."""
    try:
        line = dict(trial_fn(spec))
        line["crashed"] = False
    except Exception as err:  # any trial error is a result, not a sweep abort
        line = crash_line(spec, f"{type(err).__name__}: {err}")
        line["traceback"] = traceback.format_exc(limit=8)
    line["estimator"] = spec.estimator
    return line


def crash_line(spec: TrialSpec, why: str) -> dict[str, Any]:
    return {
        "method": spec.method,
        "scenario": spec.scenario,
        "seed": spec.seed,
        "lambda": spec.lambda_,
        "approached": False,
        "inserted": False,
        "success": False,
        "wrench_mse": None,
        "force_mse": None,
        "torque_mse": None,
        "torque_mse_tcp": None,
        "duration_s": 0.0,
        "failure_reason": f"crash: {why}",
        "recoveries": 0,
        "crashed": True,
    }


def effective_lambda(method: str, lambda_reg: float | None) -> float:
    """The lambda a method runs with; raises BenchError for an invalid override."""
    from vfal.control import method_config

    try:
        return float(method_config(method, lambda_reg=lambda_reg).insertion.lambda_reg)
    except (KeyError, ValueError) as err:
        raise BenchError(str(err).strip("'\"")) from None


def resolve_tables(
    names: Sequence[str], scenario_file: str | None = None, methods: Sequence[str] = ()
) -> list[TableDef]:
    """The named tables (all when none), optionally on another scenario and restricted to
    some methods; every name checked."""
    from vfal.control import method_names, method_problem
    from vfal.experiments.tables import table_names

    names = list(names) or table_names()
    tables = []
    for n in names:
        try:
            tables.append(get_table(n))
        except KeyError as err:
            raise BenchError(str(err.args[0])) from None
    for m in methods:
        if (problem := method_problem(m)) is not None:
            raise BenchError(problem)
    for t in tables:
        for c in t.cells:
            if c.method not in method_names():
                raise BenchError(f"table '{t.name}' names unknown method '{c.method}'")
    if scenario_file is not None:
        tables = [t.with_scenario(scenario_file) for t in tables]
    if methods:
        from dataclasses import replace

        tables = [
            replace(t, cells=tuple(c for c in t.cells if c.method in methods)) for t in tables
        ]
        if not any(t.cells for t in tables):
            raise BenchError(f"none of the tables {names} runs the methods {list(methods)}")
    return tables


def plan(
    tables: Sequence[TableDef],
    trials: int,
    estimator: str | None = None,
    out_dir: Path | None = None,
    record_seeds: int = 0,
    first_seed: int = 0,
) -> list[PlannedTrial]:
    """Every trial of the tables, shared trials merged; validates scenarios and lambdas.

    Raises:
        BenchError: trials < 1, an unknown estimator, a scenario that does not load, a lambda
            for a method that has none.
    """
    from vfal.runtime.trial import ESTIMATORS
    from vfal.scenario import ScenarioError, load_scenario

    if trials < 1:
        raise BenchError(f"--trials must be >= 1, got {trials}")
    if first_seed < 0:
        raise BenchError(f"--first-seed must be >= 0, got {first_seed}")
    if estimator is not None and estimator not in ESTIMATORS:
        raise BenchError(f"unknown estimator '{estimator}': allowed values {list(ESTIMATORS)}")
    names: dict[str, str] = {}
    planned: dict[tuple[str, str, int, float], PlannedTrial] = {}
    for t in tables:
        for c in t.cells:
            if c.scenario not in names:
                try:
                    names[c.scenario] = load_scenario(c.scenario).name
                except ScenarioError as err:
                    raise BenchError(str(err)) from None
            lam = effective_lambda(c.method, c.lambda_reg)
            for seed in range(first_seed, first_seed + trials):
                rec = None
                if out_dir is not None and seed < record_seeds:
                    rec = str(
                        out_dir
                        / RECORDINGS_DIR
                        / recording_name(c.method, names[c.scenario], lam, seed)
                    )
                spec = TrialSpec(
                    c.method, c.scenario, names[c.scenario], seed, c.lambda_reg, lam, estimator, rec
                )
                p = planned.setdefault(spec.trial_key, PlannedTrial(spec))
                if t.name not in p.tables:
                    p.tables.append(t.name)
    return list(planned.values())


def recording_name(method: str, scenario: str, lambda_: float, seed: int) -> str:
    return f"{scenario}_{method}_lam{lambda_:g}_seed{seed}.npz"


def check_out_dir(out_dir: Path) -> None:
    """Creates ``out_dir`` and checks that results can be written there."""
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        probe = out_dir / ".write_probe"
        probe.write_text("")
        probe.unlink()
        results = out_dir / RESULTS_FILE
        if results.exists() and not os.access(results, os.W_OK):
            raise PermissionError(f"{results} is not writable")
    except OSError as err:
        raise BenchError(f"output folder '{out_dir}' is not writable: {err}") from None


@contextmanager
def _thread_env() -> Iterator[None]:
    """Sets one BLAS thread for the workers spawned inside (they inherit the environment)."""
    old = {k: os.environ.get(k) for k in THREAD_ENV}
    os.environ.update(THREAD_ENV)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _run_local(
    specs: list[TrialSpec], workers: int, trial_fn: TrialFn
) -> Iterator[tuple[TrialSpec, dict[str, Any]]]:
    if workers == 1:
        for s in specs:
            yield s, safe_run(trial_fn, s)
        return
    with _thread_env(), ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
        futures = {pool.submit(safe_run, trial_fn, s): s for s in specs}
        pending = set(futures)
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in done:
                    try:
                        yield futures[f], f.result()
                    except BrokenProcessPool:
                        raise
                    except Exception as err:  # e.g. the result did not pickle
                        yield futures[f], crash_line(futures[f], f"{type(err).__name__}: {err}")
        finally:
            for f in pending:
                f.cancel()


def _run_ray(
    specs: list[TrialSpec], trial_fn: TrialFn
) -> Iterator[tuple[TrialSpec, dict[str, Any]]]:
    try:
        import ray
    except ImportError:
        raise BenchError("--backend ray needs Ray: pip install 'ray>=2.9'") from None
    if not ray.is_initialized():
        ray.init()  # a cluster's address comes from RAY_ADDRESS, as Ray reads it
    remote = ray.remote(num_cpus=1)(safe_run).options(runtime_env={"env_vars": THREAD_ENV})
    refs = {remote.remote(trial_fn, s): s for s in specs}
    try:
        while refs:
            done, _ = ray.wait(list(refs), num_returns=1)
            for ref in done:
                spec = refs.pop(ref)
                try:
                    yield spec, ray.get(ref)
                except Exception as err:  # a worker that died is a crash
                    yield spec, crash_line(spec, f"{type(err).__name__}: {err}")
    finally:
        for ref in refs:
            ray.cancel(ref)


@dataclass
class SweepSummary:
    """What a sweep did."""

    out_dir: Path
    planned: int
    skipped: int
    reused: int
    ran: int
    crashed: int
    rerecorded: int = 0
    """Finished trials run again only to write their missing recording (results not appended:
    a trial is deterministic given its seed)."""
    rerecorded_differing: int = 0
    """Of those, the ones whose rerun's results differ from the line on file (the code or the
    world changed since the line was written: its recording no longer shows that trial)."""

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["out_dir"] = str(self.out_dir)
        return d


def run_sweep(
    tables: Sequence[TableDef],
    trials: int,
    out_dir: Path,
    *,
    workers: int = 1,
    backend: str = "local",
    estimator: str | None = None,
    record_seeds: int = 0,
    limit: int | None = None,
    progress: bool = False,
    trial_fn: TrialFn = run_spec,
    allow_mixed: bool = False,
    line_fields: Mapping[str, Mapping[str, Any]] | None = None,
    first_seed: int = 0,
) -> SweepSummary:
    """Runs the trials of ``tables`` not yet in ``out_dir/results.jsonl``.

    Args:
        tables: From :func:`resolve_tables`.
        trials: Seeds per cell (first_seed..first_seed + trials - 1).
        out_dir: Results folder (created).
        workers: Local processes (1: in this process); Ray uses its cluster's CPUs.
        backend: ``local`` or ``ray``.
        estimator: Vision estimator override.
        record_seeds: Record the trials of seeds below this (NPZ under out_dir/recordings).
        limit: Run at most this many trials, then stop (a sweep cut short, for tests).
        progress: Show a progress bar.
        trial_fn: Runs one spec (module-level, so the workers can import it).
        allow_mixed: Resume into a folder whose lines were written in another environment
            (vfal.experiments.environment); by default that is refused, since trials from two
            environments are not paired.
        first_seed: The first seed of every cell (seeds from 1000 on for tuning or fitting,
            disjoint from the reported 0..99).
        line_fields: Extra fields of the results lines, by scenario name (a sweep's value).

    Raises:
        BenchError: bad input, before any trial runs.
    """
    if backend not in BACKENDS:
        raise BenchError(f"unknown backend '{backend}': allowed values {list(BACKENDS)}")
    if workers < 1:
        raise BenchError(f"--workers must be >= 1, got {workers}")
    planned = plan(tables, trials, estimator, out_dir, record_seeds, first_seed)
    envs = _environments(planned)
    check_out_dir(out_dir)
    with ResultsWriter(out_dir) as writer:
        if not allow_mixed:
            why = mixed_environment(writer.rows, envs)
            if why is not None:
                raise BenchError(
                    f"'{out_dir}' holds results from another environment ({why}): trials "
                    "from two environments are not paired; use another --out, or "
                    "--allow-mixed to add to it anyway"
                )
        for r in writer.rows:
            if r.get("estimator") != estimator:
                raise BenchError(
                    f"'{out_dir}' holds results made with estimator {r.get('estimator')!r}, "
                    f"not {estimator!r}: use another --out"
                )
        done = writer.done_keys()
        by_trial: dict[tuple[str, str, int, float], dict[str, Any]] = {}
        for r in writer.rows:
            by_trial.setdefault((r["method"], r["scenario"], int(r["seed"]), float(r["lambda"])), r)
        todo: list[PlannedTrial] = []
        # Finished trials whose recording is missing (lines resumed from elsewhere, a deleted
        # recordings folder): run again for the recording only, so that the report's figures
        # show every method, not only the trials this sweep happened to run.
        rerecord: list[TrialSpec] = []
        skipped = reused = 0
        for p in planned:
            missing = [t for t in p.tables if _key(t, p.spec) not in done]
            finished = not missing or p.spec.trial_key in by_trial
            rec = p.spec.record_path
            if finished and rec is not None and not Path(rec).exists():
                rerecord.append(p.spec)
            if not missing:
                skipped += 1
                continue
            old = by_trial.get(p.spec.trial_key)
            if old is not None:  # the same trial already ran for another table
                for t in missing:
                    writer.append({**old, "table": t})
                reused += 1
                continue
            todo.append(PlannedTrial(p.spec, missing))
        if limit is not None:
            todo = todo[:limit]
            rerecord = rerecord[: max(0, limit - len(todo))]
        tables_of = {p.spec.trial_key: p.tables for p in todo}
        specs = [p.spec for p in todo]
        rerecorded = {s.trial_key for s in rerecord}
        runs = (
            _run_ray(specs + rerecord, trial_fn)
            if backend == "ray"
            else _run_local(specs + rerecord, workers, trial_fn)
        )
        crashed = 0
        with _progress(len(specs) + len(rerecord), progress) as advance:
            differing = 0
            for spec, line in runs:
                if spec.trial_key in rerecorded:
                    differing += _differs(line, by_trial[spec.trial_key])
                else:
                    crashed += bool(line.get("crashed"))
                    env = envs[spec.scenario]
                    extra = dict(line_fields.get(spec.scenario, {})) if line_fields else {}
                    for t in tables_of[spec.trial_key]:
                        writer.append({"table": t, **line, **extra, "environment": env})
                advance(spec, line)
    return SweepSummary(
        out_dir, len(planned), skipped, reused, len(specs), crashed, len(rerecord), differing
    )


def _environments(planned: list[PlannedTrial]) -> dict[str, dict[str, Any]]:
    """The environment object of each planned scenario, by scenario name."""
    from vfal.scenario import load_scenario

    refs = {p.spec.scenario: p.spec.scenario_ref for p in planned}
    return {name: environment(load_scenario(ref)) for name, ref in refs.items()}


def _differs(line: dict[str, Any], on_file: dict[str, Any]) -> bool:
    """A rerun's results line against the one on file, wall time, table and environment
    aside."""
    volatile = {"wall_s", "table", "environment"}
    keys = (set(line) | set(on_file)) - volatile
    return any(line.get(k) != on_file.get(k) for k in keys)


def _key(table: str, spec: TrialSpec) -> Key:
    return row_key(
        {
            "table": table,
            "method": spec.method,
            "scenario": spec.scenario,
            "seed": spec.seed,
            "lambda": spec.lambda_,
        }
    )


@contextmanager
def _progress(total: int, show: bool) -> Iterator[Callable[[TrialSpec, dict[str, Any]], None]]:
    if not show or total == 0:
        yield lambda spec, line: None
        return
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    with Progress(
        TextColumn("[bold]trials"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        TextColumn("{task.description}"),
    ) as bar:
        task = bar.add_task("", total=total)

        def advance(spec: TrialSpec, line: dict[str, Any]) -> None:
            ok = "ok" if line.get("success") else (line.get("failure_reason") or "fail")
            bar.update(
                task, advance=1, description=f"{spec.method}/{spec.scenario}/{spec.seed}: {ok}"
            )

        yield advance
