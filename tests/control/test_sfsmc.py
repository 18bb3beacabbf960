"""SFSMC (eqs 36-44): the closed-loop identities of eqs 38/45 and readings item 14, both forms."""

from __future__ import annotations

import numpy as np
import pytest

from sfsmc.control.controllers import SFSMC
from sfsmc.control.design import design
from sfsmc.control.gains import SFSMCGains
from sfsmc.control.switching import D_diag, h, psi, sig, switching_constants
from sfsmc.exceptions import BoundsError, GainError
from sfsmc.model.robot import load_robot
from sfsmc.model.uncertainty import Uncertainty

from ..conftest import cached_robot

STATE = (np.array([0.7, 1.9]), np.array([0.3, -0.8]))
REFERENCE = (np.array([0.5, 2.0]), np.array([0.1, 0.2]), np.array([-0.4, 0.6]))


def reaching_terms(gains: SFSMCGains, S: np.ndarray, w: float) -> np.ndarray:
    """tau0 + tau1 of eqs 41-42/66 for a given S and w."""
    tau0 = -gains.k1 * sig(S, gains.nu1) - gains.k2 * sig(S, gains.nu2)
    return tau0 - psi(gains.rho_w, S) * w


def s_dot(gains, e, e_dot, e_ddot):
    """Eq 37 with the factor beta of readings item 3."""
    c = switching_constants(gains.delta)
    return e_ddot + (gains.c1 * h(e, c) + gains.beta * gains.c2 * D_diag(e, gains.beta - 1)) * e_dot


def w_of(controller, gains, v, tau0_minus_eta):
    return (gains.a0 + gains.a1 * v @ v + controller.sigma * np.linalg.norm(tau0_minus_eta)) / (
        1 - controller.sigma
    )


def test_paper_form_satisfies_eq_45(paper_arm):
    """M0 S_dot = tau0 + tau1 + rho, with rho = M0 q_dd + C0 q_d + g0 - tau (eq 21)."""
    gains = SFSMCGains()
    controller = SFSMC(paper_arm, gains, sigma=0.378, form="paper", m0=6.995)
    q, v = STATE
    tau = controller(0.0, q, v, REFERENCE)
    S = controller.diagnostics()["S"]
    a = paper_arm.forward_dynamics(q, v, tau)
    rho = 6.995 * a + paper_arm.nonlinear_effects(q, v, nominal=True) - tau
    e, e_dot, e_ddot = q - REFERENCE[0], v - REFERENCE[1], a - REFERENCE[2]
    lhs = 6.995 * s_dot(gains, e, e_dot, e_ddot)
    # eta of eq 39 (with beta), computed independently of the controller
    eta = 6.995 * (s_dot(gains, e, e_dot, np.zeros(2)) - REFERENCE[2]) - (
        paper_arm.nonlinear_effects(q, v, nominal=True)
    )
    assert np.allclose(lhs, tau + rho + eta, atol=1e-9)  # eq 38
    tau0 = -gains.k1 * sig(S, gains.nu1) - gains.k2 * sig(S, gains.nu2)
    w = w_of(controller, gains, v, tau0 - eta)
    assert np.allclose(lhs, reaching_terms(gains, S, w) + rho, atol=1e-9)  # eq 45


def test_paper_literal_drops_beta_and_breaks_the_identity(paper_arm):
    q, v = STATE
    exact = SFSMC(paper_arm, SFSMCGains(), sigma=0.378, m0=6.995)
    literal = SFSMC(paper_arm, SFSMCGains(), sigma=0.378, m0=6.995, paper_literal=True)
    assert not np.allclose(exact(0, q, v, REFERENCE), literal(0, q, v, REFERENCE))


@pytest.mark.parametrize("name", ["paper_2dof", "ur5"])
def test_inertia_shaped_form_satisfies_its_error_dynamics(name):
    """An exact nominal model, no disturbance: M S_dot + C S = tau0 + tau1 (readings item 14)."""
    robot = load_robot(name, uncertainty=Uncertainty(mass_scale=1.0))
    n = robot.nv
    rng = np.random.default_rng(1)
    q, v = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
    reference = (rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(-1, 1, n))
    gains = SFSMCGains()
    controller = SFSMC(robot, gains, sigma=0.1, form="inertia_shaped")
    tau = controller(0.0, q, v, reference)
    S = controller.diagnostics()["S"]
    a = robot.forward_dynamics(q, v, tau)
    e, e_dot, e_ddot = q - reference[0], v - reference[1], a - reference[2]
    lhs = robot.mass_matrix(q) @ s_dot(gains, e, e_dot, e_ddot) + robot.coriolis_matrix(q, v) @ S
    # eta = -(M a_r + C v_r + g) so tau0 - eta = tau - tau1; solve for w from the tau1 direction
    tau0 = -gains.k1 * sig(S, gains.nu1) - gains.k2 * sig(S, gains.nu2)
    a_r = reference[2] - (s_dot(gains, e, e_dot, np.zeros(n)))
    v_r = v - S
    eta = -(
        robot.mass_matrix(q) @ a_r + robot.coriolis_matrix(q, v) @ v_r + robot.gravity_torque(q)
    )
    w = w_of(controller, gains, v, tau0 - eta)
    assert np.allclose(lhs, reaching_terms(gains, S, w), atol=1e-8)


def test_unit_switching_uses_the_direction_of_s(paper_arm):
    gains = SFSMCGains(switching="unit")
    controller = SFSMC(paper_arm, gains, sigma=0.378, m0=6.995)
    smooth = SFSMC(paper_arm, SFSMCGains(), sigma=0.378, m0=6.995)
    q, v = STATE
    assert not np.allclose(controller(0, q, v, REFERENCE), smooth(0, q, v, REFERENCE))


def test_sigma_at_least_one_is_refused(paper_arm):
    with pytest.raises(BoundsError, match="sigma = 1 breaks sigma < 1"):
        SFSMC(paper_arm, SFSMCGains(), sigma=1.0, m0=1.0)
    with pytest.raises(GainError, match="form"):
        SFSMC(paper_arm, SFSMCGains(), sigma=0.3, form="magic", m0=1.0)


def test_auto_form_follows_sigma_for_the_explicit_law(paper_arm):
    arm = design(paper_arm, SFSMCGains(), samples=256, discretization="explicit")
    ur5 = design(
        cached_robot("ur5"), SFSMCGains(a0=None, a1=None), samples=256, discretization="explicit"
    )
    assert arm.form == "paper" and ur5.form == "inertia_shaped"
    # uniform 0.8 mass scale and no armature: E = I - 0.8 I, sigma = 0.2 exactly
    assert ur5.sigma == pytest.approx(0.2, abs=1e-9)
    assert ur5.a0_source.startswith("estimated") and ur5.a0 > 0
    assert "inertia-shaped" in ur5.reason


def test_the_implicit_law_is_inertia_shaped_by_default(paper_arm):
    implicit = design(paper_arm, SFSMCGains(), samples=256)
    assert implicit.form == "inertia_shaped" and "implicit" in implicit.reason


def test_inertia_shaped_sigma_of_the_paper_arm_is_below_its_paper_sigma(paper_arm):
    shaped = design(paper_arm, SFSMCGains(), form="inertia_shaped", samples=512)
    paper = design(paper_arm, SFSMCGains(), form="paper", samples=512)
    assert 0 < shaped.sigma < 0.2 < paper.sigma
