"""The report's figures (PNG, matplotlib's Agg backend, no display needed).

- :func:`plot_fin_peaks`: force/torque against time for a fixed-base insertion, the detected
  fin peaks marked (the paper's force graph).
- :func:`plot_flow`: approach -> insertion -> overall per method, drawn as stacked horizontal
  bars of approach failures, insertion failures and successes (a flow drawing in place of the
  paper's Sankey: matplotlib's Sankey lays out one flow per diagram and cannot share the
  axis that makes methods comparable).
- :func:`plot_tracking`: tracking error (the tool's offset from the hole axis) against time,
  one line per method, from recordings.
- :func:`plot_lambda`: success rate against lambda with Wilson intervals, per scenario.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from vfal.experiments.recording import Recording
    from vfal.experiments.stats import CellStats, Rate


def _figure(rows: int = 1, cols: int = 1, size: tuple[float, float] = (8.0, 4.5)) -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt.subplots(rows, cols, figsize=size, squeeze=False, constrained_layout=True)


def _save(fig: Figure, path: Path) -> Path:
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_fin_peaks(rec: Recording, path: Path) -> Path:
    """Fz, |Fxy| and |T| of the averaged wrench against time, fin peaks as vertical lines."""
    fig, ax = _figure(2, 1, (9.0, 6.0))
    t = rec["time_s"]
    w = rec["wrench_avg"]
    ax[0, 0].plot(t, w[:, 2], label="Fz [N]", color="tab:blue")
    ax[0, 0].plot(t, np.hypot(w[:, 0], w[:, 1]), label="|Fxy| [N]", color="tab:orange")
    ax[1, 0].plot(t, np.linalg.norm(w[:, 3:], axis=1), label="|T| [N m]", color="tab:green")
    peaks = [e[0] for e in rec.events() if e[1] == "fin_peak"]
    for a in (ax[0, 0], ax[1, 0]):
        for i, tp in enumerate(peaks):
            a.axvline(tp, color="tab:red", alpha=0.5, lw=0.8, label="fin peak" if i == 0 else None)
        a.legend(loc="upper left")
        a.grid(alpha=0.3)
    ax[1, 0].set_xlabel("time [s]")
    m = rec.meta
    ax[0, 0].set_title(
        f"{m.get('method')} on {m.get('scenario')}, seed {m.get('seed')}: {len(peaks)} fin peaks"
    )
    return _save(fig, path)


def plot_flow(flows: Mapping[str, CellStats], path: Path) -> Path:
    """Per method: approach failures, insertion failures, successes (trials that ran)."""
    fig, ax = _figure(1, 1, (8.0, 0.6 * len(flows) + 1.5))
    a = ax[0, 0]
    names = list(flows)
    y = np.arange(len(names))
    parts = (
        ("approach failed", "tab:gray", lambda s: s.approach.n - s.approach.k),
        ("insertion failed", "tab:orange", lambda s: s.success.n - s.success.k),
        ("inserted", "tab:green", lambda s: s.success.k),
    )
    left = np.zeros(len(names))
    for label, color, count in parts:
        v = np.array([count(flows[n]) for n in names], float)
        a.barh(y, v, left=left, color=color, label=label)
        for yi, (lo, vi) in enumerate(zip(left, v, strict=True)):
            if vi:
                a.text(lo + vi / 2, yi, f"{vi:.0f}", ha="center", va="center", fontsize=8)
        left += v
    a.set_yticks(y, names)
    a.invert_yaxis()
    a.set_xlabel("trials")
    a.set_title("approach -> insertion -> overall")
    a.legend(loc="lower right", fontsize=8)
    return _save(fig, path)


def plot_tracking(recs: Mapping[str, Recording], path: Path) -> Path:
    """The tool's lateral offset from the true hole axis against time, one line per label."""
    fig, ax = _figure()
    a = ax[0, 0]
    for label, rec in recs.items():
        a.plot(rec["time_s"], rec.lateral_error_mm(), label=label, lw=1.0)
    a.set_yscale("log")
    a.set_xlabel("time [s]")
    a.set_ylabel("lateral tracking error [mm]")
    a.grid(alpha=0.3, which="both")
    a.legend(fontsize=8)
    return _save(fig, path)


def plot_lambda(
    curves: Mapping[str, Sequence[tuple[float, Rate]]],
    adaptive: Mapping[str, Rate],
    path: Path,
) -> Path:
    """Success rate against lambda (log axis) per scenario; vfal_adaptive as a dashed line."""
    fig, ax = _figure()
    a = ax[0, 0]
    for i, (scn, pts) in enumerate(curves.items()):
        pts = sorted((lam, r) for lam, r in pts if r.value is not None and r.ci is not None)
        if not pts:
            continue
        color = f"C{i}"
        lam = np.array([p[0] for p in pts])
        val = np.array([p[1].value for p in pts], float)
        lo = np.array([p[1].ci.low for p in pts if p[1].ci is not None])
        hi = np.array([p[1].ci.high for p in pts if p[1].ci is not None])
        a.errorbar(lam, val, yerr=[val - lo, hi - val], marker="o", capsize=3, color=color)
        a.plot([], [], color=color, marker="o", label=scn)
        r = adaptive.get(scn)
        if r is not None and r.value is not None:
            a.axhline(r.value, color=color, ls="--", lw=1)
    a.plot([], [], color="k", ls="--", label="vfal_adaptive")
    a.set_xscale("log")
    a.set_ylim(-0.05, 1.05)
    a.set_xlabel("lambda [N^2/mm^2]")
    a.set_ylabel("success rate (Wilson 95%)")
    a.grid(alpha=0.3)
    a.legend(fontsize=8)
    return _save(fig, path)
