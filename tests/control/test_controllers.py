"""Every controller passes the same contract; the baselines match their equations."""

from __future__ import annotations

import numpy as np
import pytest

from sfsmc.control.controllers import CONTROLLERS, Controller, DesignContext
from sfsmc.control.controllers.nfsmc import NFSMC
from sfsmc.control.registry import build_controller
from sfsmc.control.switching import sig
from sfsmc.exceptions import GainError, ScenarioError
from sfsmc.model.plant import InvertedPendulum

from ..conftest import cached_robot

SISO = {"sfsmc_siso", "ffsmc", "nfsmc"}


def context_for(kind: str) -> DesignContext:
    plant = InvertedPendulum() if kind in SISO else cached_robot("paper_2dof")
    return DesignContext(plant, dt=1e-3, disturbance_bound=2.9, samples=256)


def states(n: int, count: int = 5, seed: int = 0):
    rng = np.random.default_rng(seed)
    for k in range(count):
        q, v = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
        reference = (rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(-1, 1, n))
        yield 1e-3 * k, q, v, reference


@pytest.mark.parametrize("kind", sorted(CONTROLLERS))
def test_contract(kind):
    """reset, shapes, finite torque for finite state, deterministic, a repr."""
    context = context_for(kind)
    n = context.plant.nv
    first, second = build_controller(kind, {}, context), build_controller(kind, {}, context)
    assert isinstance(first, Controller) and repr(first) and first.name == kind
    first.reset()
    second.reset()
    outputs = []
    for t, q, v, reference in states(n):
        tau = np.asarray(first(t, q, v, reference))
        assert tau.shape == (n,) and np.all(np.isfinite(tau))
        assert np.array_equal(tau, second(t, q, v, reference))
        outputs.append(tau)
    first.reset()
    again = [np.asarray(first(t, q, v, r)) for t, q, v, r in states(n)]
    assert all(np.array_equal(a, b) for a, b in zip(outputs, again, strict=True))
    for value in first.diagnostics().values():
        assert np.shape(value) == (n,)


@pytest.mark.parametrize("kind", sorted(CONTROLLERS))
def test_unknown_gain_lists_the_accepted_ones(kind):
    with pytest.raises(ScenarioError, match=r"unknown gain 'bogus' \(accepted: "):
        build_controller(kind, {"bogus": 1.0}, context_for(kind))


def test_unknown_controller_lists_the_registry():
    with pytest.raises(ScenarioError, match=r"unknown controller 'pid'.*ftsmc.*sfsmc"):
        build_controller("pid", {}, context_for("sfsmc"))


def test_gain_rules_are_enforced():
    with pytest.raises(GainError, match="gamma2"):
        build_controller("ftsmc", {"gamma2": 2.5}, context_for("ftsmc"))
    with pytest.raises(GainError, match="alpha1"):
        build_controller("itsmc", {"alpha1": 1.5}, context_for("itsmc"))
    with pytest.raises(GainError, match="m1/n1"):
        build_controller("nfsmc", {"m1": 3}, context_for("nfsmc"))
    with pytest.raises(GainError, match="a1"):
        build_controller("ffsmc", {"a1": 1.9}, context_for("ffsmc"))


def test_ftsmc_is_eq_76_with_the_nominal_model(paper_arm):
    """tau = -M0 [M2 S + (zeta + M1) S/||S|| + F2 + Gamma2^-1 (I + Gamma1 D(e)) Sig(e_dot)]."""
    controller = build_controller("ftsmc", {}, context_for("ftsmc"))
    q, v = np.array([0.6, 1.7]), np.array([0.2, -0.4])
    q_d, v_d, a_d = np.array([0.5, 1.9]), np.array([0.1, 0.1]), np.array([0.3, -0.2])
    tau = controller(0.0, q, v, (q_d, v_d, a_d))
    e, e_dot = q - q_d, v - v_d
    g1, g2 = 2.0, 5.0 / 3.0
    S = e + sig(e, g1) + sig(e_dot, g2)
    M0 = paper_arm.mass_matrix(q, nominal=True)
    zeta = np.linalg.norm(np.linalg.inv(M0), 2) * (12 + 2.2 * np.linalg.norm(q) + 2.8 * v @ v)
    F2 = -np.linalg.solve(M0, paper_arm.nonlinear_effects(q, v, nominal=True)) - a_d
    bracket = (
        2 * S
        + (zeta + 2) * S / np.linalg.norm(S)
        + F2
        + (1 + g1 * np.abs(e) ** (g1 - 1)) / g2 * sig(e_dot, 2 - g2)
    )
    assert np.allclose(tau, -M0 @ bracket, atol=1e-10)


def test_nfsmc_law_gives_the_fixed_time_reaching_law():
    """With the re-derived eq 100: S_dot = -mu (a2 sig^(m2/n2) + c2 sig^(p2/q2))(S) - ..."""
    plant = InvertedPendulum(disturbance=False)
    controller = NFSMC.from_spec({"gamma": 1e-12}, DesignContext(plant))
    q, v = np.array([0.4]), np.array([0.9])
    reference = (np.array([0.1]), np.array([0.3]), np.array([-0.5]))
    u = controller(0.0, q, v, reference)
    e1, e2 = q - reference[0], v - reference[1]
    e2_dot = plant.forward_dynamics(q, v, u) - reference[2]
    power, excess = 9 / 7, 9 / 5 - 7 / 9
    kappa = 1 / (2 * abs(e1) ** excess + 2)
    kappa_dot = -(kappa**2) * 2 * excess * sig(e1, excess - 1) * e2
    S = e1 + sig(kappa * e2, power)
    s_dot = e2 + power * np.abs(kappa * e2) ** (power - 1) * (kappa_dot * e2 + kappa * e2_dot)
    g = np.abs(e2) ** (power - 1)
    mu = np.where(g <= 0.1, np.sin(0.5 * np.pi * g / 0.1), 1.0)
    target = -mu * (sig(S, 5 / 3) + sig(S, 5 / 9))
    assert np.allclose(s_dot, target, atol=1e-9)


def test_siso_controllers_refuse_a_plant_without_closed_form_gain(paper_arm):
    controller = build_controller("ffsmc", {}, DesignContext(paper_arm))
    with pytest.raises(ScenarioError, match="closed-form"):
        controller(0.0, np.zeros(2), np.zeros(2), (np.zeros(2),) * 3)
