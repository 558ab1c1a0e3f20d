"""The sign decision: with the reaction convention and G_u = -k0 I, the prior alone steps away
from a lateral wall and into the hole (method notes, "Sign conventions")."""

from __future__ import annotations

import numpy as np

from vfal.control.config import LMLConfig
from vfal.control.lml import prior_G
from vfal.control.vision_regularised import expected_force, shape_step, solve_control

K_WALL = 3.0  # N/mm, wall stiffness of the synthetic environment
K_FIN = 2.0  # N/mm, resistance of the hole along its axis
X_WALL = 0.0  # mm: the wall surface, on the tool's +x side
Z_ENTRY = 0.0  # mm: resistance starts here; +z is deeper into the hole


def spring_wall(p: np.ndarray) -> np.ndarray:
    """Reaction on the tool (project convention): a wall at +x pushes back along -x, the hole
    resists deeper insertion along -z."""
    F = np.zeros(6)
    F[0] = -K_WALL * max(0.0, p[0] - X_WALL)
    F[2] = -K_FIN * max(0.0, p[2] - Z_ENTRY)
    return F


def _run(G: np.ndarray, lam: float, shaped: bool, cycles: int = 30) -> np.ndarray:
    p = np.array([1.0, 0.0, 0.5, 0.0, 0.0, 0.0])  # 1 mm into the wall, 0.5 mm past the entry
    trace = [p.copy()]
    for _ in range(cycles):
        F = spring_wall(p)
        u = solve_control(G, p, F, expected_force(F, 1.0, -30.0), p.copy(), lam, ridge=1e-9)
        if shaped:
            u = shape_step(u, 0.0, 0.04, 0.4, 0.1)
        p = p + u
        trace.append(p.copy())
    return np.array(trace)


def test_prior_alone_moves_away_from_wall_and_into_hole() -> None:
    G0 = prior_G(LMLConfig(prior_stiffness_n_per_mm=1.0))
    # Raw solve: 10 cycles of ~1 mm stay short of F_max (-30 N at 15 mm with K_FIN); shaped:
    # 30 cycles of the 0.04 mm insertion step.
    for shaped, cycles in ((False, 10), (True, 30)):
        tr = _run(G0, 0.0, shaped, cycles)
        assert tr[-1, 0] <= X_WALL + 1e-9  # left the wall (the force is relieved) ...
        assert np.all(np.diff(tr[:, 0]) <= 1e-12)  # ... moving only away from it
        assert tr[-1, 2] > tr[0, 2] + 0.5  # went deeper, +z
        assert np.all(np.diff(tr[:, 2]) > 0.0)


def test_papers_literal_prior_would_do_the_opposite() -> None:
    # The check above can fail: the paper's G_u = +I with the same reaction convention drives
    # the peg into the wall and out of the hole.
    G_paper = prior_G(LMLConfig())
    G_paper[:, 12:18] = np.eye(6)
    tr = _run(G_paper, 0.0, shaped=False, cycles=3)
    assert tr[-1, 0] > tr[0, 0]
    assert tr[-1, 2] < tr[0, 2]
