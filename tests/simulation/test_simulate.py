"""Closed-loop simulation: RK4 on ABA under a zero-order hold, divergence, limits, metrics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sfsmc.cases.metrics import compute_metrics, settling_time
from sfsmc.control.controllers import Controller
from sfsmc.control.design import design
from sfsmc.control.gains import SFSMCGains
from sfsmc.exceptions import ScenarioError, SimulationError
from sfsmc.simulation.disturbances import NoDisturbance, PaperEq72
from sfsmc.simulation.loop import simulate
from sfsmc.simulation.references import PaperExponential, Quintic
from sfsmc.simulation.results import SimulationResult

from ..conftest import cached_robot


class ConstantTorque(Controller):
    def __init__(self, tau):
        self.tau = np.asarray(tau, dtype=float)

    def __call__(self, t, q, v, reference):
        return self.tau


class GravityCompensation(Controller):
    def __init__(self, robot):
        self.robot = robot

    def __call__(self, t, q, v, reference):
        return self.robot.gravity_torque(q)


def test_free_fall_of_the_1dof_link_conserves_energy():
    link = cached_robot("paper_1dof")
    hold = Quintic(start=[0.0], goal=[0.0], duration=1.0)
    result = simulate(
        link, ConstantTorque([0.0]), hold, NoDisturbance(1), [1.0], [0.0], duration=2.0
    )
    inertia = link.mass_matrix(np.zeros(1))[0, 0]
    weight = link.gravity_torque(np.zeros(1))[0]  # m g r = 1.14 N m (to the URDF's 6 digits)
    energy = 0.5 * inertia * result.v[:, 0] ** 2 + weight * np.sin(result.q[:, 0])
    assert np.ptp(energy) < 1e-9


def test_gravity_compensation_holds_the_arm_still(paper_arm):
    hold = Quintic(start=[0.3, 0.4], goal=[0.3, 0.4], duration=1.0)
    result = simulate(
        paper_arm, GravityCompensation(paper_arm), hold, NoDisturbance(2), [0.3, 0.4], duration=0.5
    )
    # the ZOH torque is exact at each sample and drifts only by what it misses in between
    assert np.abs(result.q - [0.3, 0.4]).max() < 1e-12


def test_default_substeps_are_converged(paper_arm):
    """4 RK4 substeps agree with 16 to far below the tracking error (shown in the README)."""
    gains = SFSMCGains()
    runs = {}
    for substeps in (1, 4, 16):
        controller = design(paper_arm, gains, form="paper", samples=256).controller()
        runs[substeps] = simulate(
            paper_arm,
            controller,
            PaperExponential(),
            PaperEq72(),
            [1.0, 1.5],
            duration=3.0,
            substeps=substeps,
        )
    gap_4 = np.abs(runs[4].q - runs[16].q).max()
    gap_1 = np.abs(runs[1].q - runs[16].q).max()
    assert gap_4 < 1e-8 and gap_4 < gap_1
    assert gap_4 < 1e-3 * np.abs(runs[16].e[runs[16].t >= 2]).max()


def test_divergence_is_reported_with_time_and_joint(paper_arm):
    hold = Quintic(start=[0.0, 0.0], goal=[0.0, 0.0], duration=1.0)
    with pytest.raises(SimulationError, match=r"diverged at t = \d+\.\d+ s: joint 'joint\d'"):
        simulate(
            paper_arm, ConstantTorque([1e6, -1e6]), hold, NoDisturbance(2), [0, 0], duration=5.0
        )


def test_non_finite_torque_is_reported(paper_arm):
    hold = Quintic(start=[0.0, 0.0], goal=[0.0, 0.0], duration=1.0)
    with pytest.raises(SimulationError, match="non-finite"):
        simulate(
            paper_arm, ConstantTorque([np.nan, 0]), hold, NoDisturbance(2), [0, 0], duration=0.1
        )


def test_bad_settings_and_initial_state(paper_arm):
    ref, dist, ctrl = PaperExponential(), NoDisturbance(2), ConstantTorque([0, 0])
    with pytest.raises(ScenarioError, match="dt"):
        simulate(paper_arm, ctrl, ref, dist, [0, 0], dt=0.0)
    with pytest.raises(ScenarioError, match="whole number of samples"):
        simulate(paper_arm, ctrl, ref, dist, [0, 0], dt=0.003, duration=1.0)
    with pytest.raises(ScenarioError, match=r"initial_state\.q has 3 entries"):
        simulate(paper_arm, ctrl, ref, dist, [0, 0, 0])
    with pytest.raises(ScenarioError, match="substeps"):
        simulate(paper_arm, ctrl, ref, dist, [0, 0], substeps=0)


def test_nan_reference_is_refused(paper_arm):
    class Broken(Quintic):
        def evaluate(self, t):
            q, v, a = super().evaluate(t)
            return q * np.nan, v, a

    broken = Broken(start=[0.0, 0.0], goal=[1.0, 1.0], duration=1.0)
    with pytest.raises(ScenarioError, match="reference is not finite"):
        simulate(paper_arm, ConstantTorque([0, 0]), broken, NoDisturbance(2), [0, 0])


def test_effort_limits_clip_and_are_counted():
    pendulum = cached_robot("paper_1dof")  # effort limit 10 N m
    hold = Quintic(start=[0.0], goal=[0.0], duration=1.0)
    result = simulate(
        pendulum,
        ConstantTorque([50.0]),
        hold,
        NoDisturbance(1),
        [0.0],
        duration=0.05,
        effort_limits=True,
    )
    assert np.all(result.tau == 10.0) and np.all(result.tau_commanded == 50.0)
    assert result.saturated.all()


def test_paper_table2_case_settles_before_t_max(paper_arm):
    """Section IV.A: the errors settle well before T_max = 4.21 s; IAE near Table 2's."""
    sfsmc_design = design(paper_arm, SFSMCGains(), form="paper", discretization="explicit")
    controller = sfsmc_design.controller()
    result = simulate(
        paper_arm, controller, PaperExponential(), PaperEq72(), [1.0, 1.5], duration=10.0
    )
    metrics = compute_metrics(result, paper_arm, start=2.0, delta=0.3)
    assert metrics.settling_time_delta < 1.0 < sfsmc_design.settling.T_max
    assert metrics.settling_time_tolerance < 2.0
    assert 0.5 * 3.1463e-4 < metrics.iae < 2 * 3.1463e-4
    assert metrics.eci == pytest.approx(metrics.eci_floor, rel=0.05)


def test_result_round_trips_through_npz(tmp_path, paper_arm):
    hold = Quintic(start=[0.0, 0.0], goal=[0.1, 0.1], duration=0.05)
    result = simulate(
        paper_arm, GravityCompensation(paper_arm), hold, NoDisturbance(2), [0, 0], duration=0.05
    )
    loaded = SimulationResult.load(result.save(tmp_path / "trajectory.npz"))
    for name, array in result.arrays().items():
        assert np.array_equal(getattr(loaded, name), array, equal_nan=True), name
    assert loaded.joint_names == result.joint_names and loaded.dt == result.dt


def test_settling_time_is_the_last_entry_into_the_set():
    t = np.arange(6.0)
    assert settling_time(t, np.array([0, 1, 0, 1, 1, 1], bool)) == 3.0
    assert settling_time(t, np.ones(6, bool)) == 0.0
    assert math.isinf(settling_time(t, np.array([1, 1, 1, 1, 1, 0], bool)))


def test_metrics_of_a_known_signal(paper_arm):
    hold = Quintic(start=[0.0, 0.0], goal=[0.0, 0.0], duration=1.0)
    result = simulate(
        paper_arm, GravityCompensation(paper_arm), hold, NoDisturbance(2), [0.0, 0.0], duration=0.01
    )
    result.e = np.tile([3e-3, 4e-3], (len(result.t), 1))
    metrics = compute_metrics(result, paper_arm, start=0.0, tolerance=1e-3)
    assert metrics.iae == pytest.approx(5e-3)
    assert metrics.eci == pytest.approx(np.linalg.norm(paper_arm.gravity_torque([0, 0])))
    assert metrics.eci_floor == pytest.approx(metrics.eci)
    assert math.isinf(metrics.settling_time_tolerance) and metrics.settling_time_delta == 0
