"""The paper's tables as registered definitions: which cells (method x scenario x lambda) each
one runs, and where the paper's numbers for each row are (paper_results.yaml).

Scenarios: ``1d`` is the 1D base with the cylinder nut, ``3d`` the 3D base with the cross-fin
nut (paper: Experiment Setup); ``double_speed`` puts the main methods on the 1D base at double
speed (``1d_fast``: the paper's Experiment 4, a demonstration without numbers); the
``adaptive_lambda`` table goes beyond the paper and runs on every built-in moving scenario.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from enum import StrEnum


class TableKind(StrEnum):
    SUCCESS = "success"
    """Success rate and full wrench MSE (the main table and most ablations)."""
    FORCE_TORQUE = "force_torque"
    """Force, torque and full wrench MSE side by side."""
    FULL_SYSTEM = "full_system"
    """Approach / insertion / overall counts."""


@dataclass(frozen=True)
class Cell:
    """One row of a table: a method on a scenario, at a lambda.

    Attributes:
        method: A name of :func:`vfal.control.method_names`.
        scenario: A built-in scenario name or a scenario file.
        lambda_reg: Overrides the method's lambda [N^2/mm^2]; None keeps the method's own.
        label: The row's name in the report.
        paper: Keys into paper_results.yaml for the paper's row; None where it has none.
    """

    method: str
    scenario: str
    lambda_reg: float | None = None
    label: str = ""
    paper: tuple[str, ...] | None = None

    @property
    def row_label(self) -> str:
        return self.label or self.method


@dataclass(frozen=True)
class TableDef:
    """A registered table.

    Attributes:
        name: What ``vfal bench NAME`` runs.
        title: The report's heading.
        kind: Which columns the report shows.
        cells: The rows, in the paper's order.
        note: How the table relates to the paper's (shown under it in the report).
    """

    name: str
    title: str
    kind: TableKind
    cells: tuple[Cell, ...]
    note: str = ""

    def with_scenario(self, scenario: str) -> TableDef:
        """The same table with every cell on ``scenario`` (``vfal bench --scenario FILE``);
        rows that become identical are merged and lose their paper reference."""
        seen: set[tuple[str, float | None]] = set()
        cells = []
        for c in self.cells:
            if (c.method, c.lambda_reg) in seen:
                continue
            seen.add((c.method, c.lambda_reg))
            cells.append(replace(c, scenario=scenario, paper=None))
        return replace(self, cells=tuple(cells))


MAIN_METHODS = ("vision", "admittance", "online_learning", "sync_vfal", "vfal")
_MAIN_1D = ("main_table", "base_1d_cylinder_nut")
_MAIN_3D = ("main_table", "base_3d_crossfin_nut")
LAMBDAS = (1.0, 0.1, 0.01)
MOVING_SCENARIOS = ("1d", "1d_fast", "3d", "2d_human")
# Where the paper's VFAL breaks (docs/results/agile), beside the paper's moving bases.
BEYOND_SCENARIOS = (
    "1d",
    "3d",
    "2d_human",
    "1d_fast",
    "1d_occluded_approach",
    "1d_occluded_insertion",
    "2d_human_agile",
    "3d_agile",
)
BEYOND_METHODS = (
    "vision",
    "admittance",
    "vfal",
    "vfal_plus",
    "vfal_plus_retreat",
    "vfal_plus_no_relief",
    "vfal_plus_slow_twist",
    "vfal_plus_steady_filter",
    "vfal_plus_slow_insert",
    "vfal_plus_no_search",
    "vfal_plus_no_tracking",
)


def _lambda_label(lam: float) -> str:
    return f"vfal (lambda={lam:g})"


TABLES: dict[str, TableDef] = {
    t.name: t
    for t in (
        TableDef(
            "main",
            "Main table: success rate and full wrench MSE on the 1D and 3D mobile bases",
            TableKind.SUCCESS,
            tuple(Cell(m, "1d", paper=(*_MAIN_1D, m)) for m in MAIN_METHODS)
            + tuple(Cell(m, "3d", paper=(*_MAIN_3D, m)) for m in MAIN_METHODS),
            "Paper: Table I (real cell, 10 trials per method that reached the insertion stage).",
        ),
        TableDef(
            "online_learning",
            "Ablation on online learning (3D mobile base)",
            TableKind.SUCCESS,
            (
                Cell(
                    "vfal_no_online_learning",
                    "3d",
                    paper=("ablation_online_learning_3d", "vfal_without_online_learning"),
                ),
                Cell("vfal", "3d", paper=("ablation_online_learning_3d", "vfal")),
            ),
        ),
        TableDef(
            "lambda",
            "Ablation on lambda selection (3D mobile base)",
            TableKind.SUCCESS,
            tuple(
                Cell("vfal", "3d", lam, _lambda_label(lam), ("ablation_lambda_3d", str(lam)))
                for lam in LAMBDAS
            ),
        ),
        TableDef(
            "controller",
            "Ablation on the robot controller (3D mobile base)",
            TableKind.SUCCESS,
            tuple(
                Cell(m, "3d", paper=("ablation_controller_3d", m))
                for m in ("sync_vfal", "high_frequency_controller", "vfal")
            ),
        ),
        TableDef(
            "force_torque",
            "Ablation on force/torque (3D mobile base)",
            TableKind.FORCE_TORQUE,
            tuple(Cell(m, "3d", paper=("ablation_force_torque_3d", m)) for m in MAIN_METHODS),
            "The torque is the sensor's, about its origin on the tool axis (75 mm above the "
            "nut's tip in the built-in cell; results field `torque_mse`; about the tip: "
            "`torque_mse_tcp`). The paper's torque is 0.12-0.14 times its force MSE for every "
            "method, a lever of 0.34-0.38 m: its sensor sat further from the contact than the "
            "simulated gripper's 75 mm.",
        ),
        TableDef(
            "full_system",
            "Ablation on the full system (3D mobile base)",
            TableKind.FULL_SYSTEM,
            tuple(Cell(m, "3d", paper=("ablation_full_system_3d", m)) for m in MAIN_METHODS),
            "The paper collected trials until 10 reached the insertion stage, so its trial "
            "counts differ per method; here every method runs the same N seeds.",
        ),
        TableDef(
            "double_speed",
            "The 1D base at double speed (paper: Experiment 4, a demonstration)",
            TableKind.SUCCESS,
            tuple(Cell(m, "1d_fast") for m in MAIN_METHODS),
            "No paper numbers: the paper shows VFAL on the 1D base at double the main "
            "experiment's speed in its video only. The base's cable is driven at 80 mm/s "
            "(`1d_fast`), the rest as `1d`.",
        ),
        TableDef(
            "adaptive_lambda",
            "Beyond the paper: adaptive lambda against the fixed lambdas, every moving scenario",
            TableKind.SUCCESS,
            tuple(
                c
                for s in MOVING_SCENARIOS
                for c in (
                    Cell("vfal_adaptive", s),
                    *(Cell("vfal", s, lam, _lambda_label(lam)) for lam in LAMBDAS),
                )
            ),
            "No paper numbers: vfal_adaptive is this project's extension.",
        ),
        TableDef(
            "fairness",
            "Fair ablations: the jam recovery and the axial stiffness floor moved between methods",
            TableKind.SUCCESS,
            tuple(
                Cell(m, s)
                for s in ("1d", "3d")
                for m in (
                    "admittance",
                    "admittance_jam_recovery",
                    "online_learning",
                    "online_learning_jam_recovery",
                    "online_learning_no_axial_floor",
                    "vfal",
                    "vfal_no_jam_recovery",
                    "vfal_no_axial_floor",
                )
            ),
            "No paper numbers: the paper's recovery is part of VFAL, and the axial floor is this "
            'project\'s (docs/control.md, "The axial stiffness floor"); each row moves one of '
            "them to or from a method.",
        ),
        TableDef(
            "beyond",
            "Beyond the paper: VFAL+ and its ablations where the paper's VFAL breaks",
            TableKind.SUCCESS,
            tuple(Cell(m, s) for s in BEYOND_SCENARIOS for m in BEYOND_METHODS),
            'No paper numbers: vfal_plus is this project\'s method (docs/control.md, "VFAL+"); '
            "each vfal_plus_* row removes one of its ingredients.",
        ),
    )
}


def table_names() -> list[str]:
    return list(TABLES)


def get_table(name: str) -> TableDef:
    """The registered table ``name``.

    Raises:
        KeyError: unknown name (the message lists the known ones).
    """
    if name not in TABLES:
        raise KeyError(f"unknown table '{name}': allowed values {table_names()}")
    return TABLES[name]
