"""The inertia-shaped implicit law's effort box: the projection of its free correction
(readings item 29), against its optimality conditions and on the start that broke the single
Jacobi pass it replaced."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import sfsmc
from sfsmc.control.sfsmc_step import _box_projection


def coupled_inertia(rng: np.random.Generator, n: int, coupling: float) -> np.ndarray:
    """An SPD matrix whose normalised off-diagonal entries reach ``coupling`` (Z1's joints 2-4
    couple at 0.9), with diagonal entries over three decades (a light wrist)."""
    a = rng.normal(size=(n, n))
    correlation = a @ a.T + (1.0 - coupling) * n * np.eye(n)
    d = np.sqrt(np.diag(correlation))
    scale = 10.0 ** rng.uniform(-3, 0, size=n)
    return (correlation / np.outer(d, d)) * np.sqrt(np.outer(scale, scale))


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(2, 7), st.floats(0.0, 0.95))
def test_the_projection_meets_its_optimality_conditions(seed, n, coupling):
    """min 1/2 (u - u_free)' M (u - u_free) over |base + M u| <= effort: the torque is in the
    box, a joint strictly inside keeps its free correction, a joint at its upper bound falls
    short of it (u <= u_free), at its lower bound goes beyond it (u >= u_free); a free torque
    inside the box is returned as it is."""
    rng = np.random.default_rng(seed)
    M = coupled_inertia(rng, n, coupling)
    effort = rng.uniform(1.0, 60.0, size=n)
    base = rng.uniform(-0.8, 0.8, size=n) * effort
    u_free = np.linalg.solve(M, rng.normal(scale=3.0, size=n) * effort)
    tau, side = np.empty(n), np.empty(n)
    _box_projection(M, base, u_free, effort, tau, side)
    scale = 1e-9 * (1.0 + np.abs(effort))
    assert np.all(np.abs(tau) <= effort + scale)
    u = np.linalg.solve(M, tau - base)
    multiplier = u_free - u  # W (tau_free - tau): >= 0 at an upper bound, <= 0 at a lower one
    tolerance = 1e-7 * (1.0 + np.abs(u_free))
    inside = np.abs(tau) < effort - scale
    assert np.all(np.abs(multiplier[inside]) <= tolerance[inside])
    upper, lower = tau >= effort - scale, tau <= -effort + scale
    assert np.all(multiplier[upper] >= -tolerance[upper])
    assert np.all(multiplier[lower] <= tolerance[lower])


def test_z1_with_friction_from_the_start_that_ran_away_tracks(tmp_path):
    """Z1 with 1.5 N m of Coulomb friction and 0.5 N m s/rad viscous on every joint, from the
    worst start of a 50-start campaign: the single Jacobi pass turned joint 2's saturated torque
    round (free -1892 N m, sent +30.9) and the arm went over the top at 13.9 rad/s; the
    projection tracks it, inside the limits."""
    start = [0.026809038806932417, 0.8664170633407855, -0.9230114867980681]
    start += [-0.6714432042298992, -0.20246316593046243, -1.96812726564646]
    goal = [0.5268090388069324, 1.3664170633407855, -1.423011486798068]
    goal += [-1.1714432042298992, 0.29753683406953757, -2.234021442552742]
    q0 = [-0.22397560574966313, 0.6796872033218061, -2.596447818393533]
    q0 += [0.44917324392721536, 0.3560181202646211, -2.4808513807956913]
    v0 = [1.6923520289361478, 0.48270310995355253, -2.1134291565828027]
    v0 += [-1.0762331041293218, -0.8101278152335436, 2.3630282482989133]
    scenario = tmp_path / "z1_friction.toml"
    scenario.write_text(
        f"""robot = "z1"
[reference]
kind = "quintic"
start = {start!r}
goal = {goal!r}
duration = 3.0
[initial_state]
q = {q0!r}
v = {v0!r}
[simulation]
duration = 6.0
[plant]
coulomb_friction = 1.5
viscous_friction = 0.5
"""
    )
    run = sfsmc.track(scenario)
    case = run.cases[0]
    assert case.verdict.failures == ()
    assert max(case.metrics.final_abs_error) < 1e-2
