"""Inertia and uncertainty bounds (eqs 25-29) by sampling the joint space."""

from __future__ import annotations

import numpy as np
import pytest

from sfsmc.exceptions import BoundsError
from sfsmc.model.bounds import estimate_inertia_bounds, estimate_uncertainty_bounds, sampling_box
from sfsmc.model.robot import load_robot

from ..conftest import cached_robot
from ..random_arm import random_arm_urdf


def test_paper_arm_inertia_bounds(paper_arm):
    b = estimate_inertia_bounds(paper_arm, samples=1024)
    # eq 68 on a dense grid of q2 (M does not depend on q1)
    h1, h2, h3, h4 = 7.96, 1.2, 0.96, 5.96
    c = np.cos(np.linspace(-np.pi, np.pi, 200001))
    m = np.stack([h1 + 2 * h2 * c, h3 + h2 * c, h3 + h2 * c, np.full_like(c, h4)], -1)
    eig = np.linalg.eigvalsh(m.reshape(-1, 2, 2))
    assert b.lambda_max == pytest.approx(eig[:, 1].max(), rel=1e-9)
    assert b.lambda_min == pytest.approx(eig[:, 0].min(), rel=1e-9)
    assert b.gamma1 == pytest.approx(0.0889, abs=1e-4)
    assert b.gamma2 == pytest.approx(0.197, abs=1e-3)
    assert b.sigma == pytest.approx(0.38, abs=0.005)
    # the paper's M0 = 6.89 I is 2/(gamma1 + gamma2) with gamma rounded to 0.09 and 0.2
    assert b.m0 == pytest.approx(6.995, abs=1e-3)
    assert 2 / (round(b.gamma1, 2) + round(b.gamma2, 1)) == pytest.approx(6.89, abs=0.01)


def test_base_joint_is_not_sampled_for_inertia(paper_arm):
    lower, upper = sampling_box(paper_arm, include_base_joints=False)
    assert lower[0] == upper[0] == 0.0 and upper[1] > lower[1]


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_sampled_extremes_agree_with_a_dense_search(name):
    robot = cached_robot(name)
    default = estimate_inertia_bounds(robot)
    dense = estimate_inertia_bounds(robot, samples=65536, seed=7, starts=12)
    assert default.lambda_min == pytest.approx(dense.lambda_min, rel=5e-3)
    assert default.lambda_max == pytest.approx(dense.lambda_max, rel=5e-3)
    assert default.sigma > 0.99  # readings item 14: real arms have sigma close to 1


def test_refinement_never_makes_extremes_worse():
    b = estimate_inertia_bounds(cached_robot("ur5"), samples=256)
    assert b.lambda_min <= b.sampled_lambda_min and b.lambda_max >= b.sampled_lambda_max
    assert all(change >= 0 for change in b.refinement)


def test_same_seed_same_bounds_other_seed_other_samples(paper_arm):
    ur5 = cached_robot("ur5")
    a = estimate_inertia_bounds(ur5, samples=128, seed=3, refine=False)
    b = estimate_inertia_bounds(ur5, samples=128, seed=3, refine=False)
    c = estimate_inertia_bounds(ur5, samples=128, seed=4, refine=False)
    assert a == b and a.sampled_lambda_min != c.sampled_lambda_min


def test_uncertainty_bounds_give_eq_29_constants(paper_arm):
    u = estimate_uncertainty_bounds(paper_arm, sigma=0.378, disturbance_bound=2.915, samples=2048)
    # g is linear in the masses: the nominal model (0.8 x) leaves 20 % of g uncertain
    assert u.G_m == pytest.approx(0.2 * u.G_M, rel=1e-9)
    # max ||g|| = (m1 + m2) r1 g + m2 r2 g at q = 0 (stretched horizontal)
    assert pytest.approx(np.hypot(2 * 9.8 + 1.2 * 9.8, 1.2 * 9.8), rel=1e-2) == u.G_M
    assert u.a0 == pytest.approx(0.378 * (u.G_M + 2.915) + u.G_m + 2.915)
    assert u.a1 == pytest.approx(0.378 * u.C_M + u.C_m)
    assert u.C_m == pytest.approx(0.2 * u.C_M, rel=1e-9)


def test_massless_chain_is_singular(tmp_path):
    text = (cached_robot("paper_2dof").source.urdf).read_text().replace('value="1.5"', 'value="0"')
    path = tmp_path / "massless.urdf"
    path.write_text(text)
    robot = load_robot(path)  # no rotor parameters: joint2 then moves nothing
    with pytest.raises(BoundsError, match=r"singular.*joint2"):
        estimate_inertia_bounds(robot, samples=64)


@pytest.mark.parametrize("seed", [0, 6])
def test_default_extremes_converge_to_a_dense_multistart_optimum(tmp_path, seed):
    """Held-out arms: random axes, two continuous joints, a fixed flange (issue 13). Seed 0's
    lambda_min sits on a corner the old 4096 points and 4 refinements missed by 1.1 %."""
    path = tmp_path / f"random{seed}.urdf"
    path.write_text(random_arm_urdf(seed))
    robot = load_robot(path)
    default = estimate_inertia_bounds(robot)
    assert default.converged and default.rounds >= 2 and max(default.last_change) < 1e-4
    dense = estimate_inertia_bounds(robot, samples=32768, seed=11, starts=48)
    assert default.lambda_min == pytest.approx(dense.lambda_min, rel=5e-4)
    assert default.lambda_max == pytest.approx(dense.lambda_max, rel=5e-4)
    assert default.lambda_min <= dense.lambda_min * (1 + 1e-9)  # never worse, here


def test_a_budget_too_short_is_reported_as_not_converged(paper_arm):
    b = estimate_inertia_bounds(paper_arm, budget=1e-6)
    assert b.rounds == 1 and not b.converged
