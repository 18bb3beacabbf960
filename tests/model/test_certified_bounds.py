"""Certified enclosures of the inertia and model-error bounds (issue 13, parts 2 and 3)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sfsmc.cases.serialize import jsonable
from sfsmc.control.fixed_time import settling_bounds
from sfsmc.control.gains import SFSMCGains
from sfsmc.exceptions import BoundsError
from sfsmc.model.bounds import estimate_inertia_bounds, estimate_model_error_bounds, sampling_box
from sfsmc.model.certified_bounds import (
    _Eigen,
    _GeneralisedEigen,
    _ModelError,
    certify_inertia_bounds,
    certify_model_error_bounds,
    proportional_factor,
)
from sfsmc.model.inertia_polynomial import fit_inertia_polynomial, robot_inertia_polynomial
from sfsmc.model.robot import load_robot
from sfsmc.model.uncertainty import Uncertainty

from ..conftest import cached_robot

# eqs 68-71 with H4 = J2 + m2 r2^2 (robots/paper_2dof/README.md)
R1, R2, J1, J2 = 1.0, 0.8, 5.0, 5.0


def paper_mass_matrix(q2: np.ndarray, m1: float = 0.5, m2: float = 1.5) -> np.ndarray:
    h1 = (m1 + m2) * R1**2 + m2 * R2**2 + J1
    h2, h3, h4 = m2 * R1 * R2, m2 * R2**2, J2 + m2 * R2**2
    c = np.cos(q2)
    rows = [[h1 + 2 * h2 * c, h3 + h2 * c], [h3 + h2 * c, np.full_like(c, h4)]]
    return np.moveaxis(np.array(rows), (0, 1), (-2, -1))


def random_robot_urdf(seed: int) -> str:
    """A 4-joint chain with random axes, origins and inertias: revolute (on the base),
    continuous, prismatic, revolute."""
    rng = np.random.default_rng(seed)
    kinds = ["revolute", "continuous", "prismatic", "revolute"]
    links = ['<link name="base"/>']
    joints = []
    for i, kind in enumerate(kinds, start=1):
        mass = rng.uniform(0.5, 3.0)
        rotation = Rotation.random(random_state=rng.integers(1 << 31)).as_matrix()
        inertia = rotation @ np.diag(rng.uniform(0.01, 0.2, 3)) @ rotation.T
        com = rng.uniform(-0.2, 0.2, 3)
        links.append(
            f'<link name="l{i}"><inertial><origin xyz="{com[0]} {com[1]} {com[2]}"/>'
            f'<mass value="{mass}"/><inertia ixx="{inertia[0, 0]}" ixy="{inertia[0, 1]}" '
            f'ixz="{inertia[0, 2]}" iyy="{inertia[1, 1]}" iyz="{inertia[1, 2]}" '
            f'izz="{inertia[2, 2]}"/></inertial></link>'
        )
        axis = rng.standard_normal(3)
        axis /= np.linalg.norm(axis)
        xyz, rpy = rng.uniform(-0.4, 0.4, 3), rng.uniform(-np.pi, np.pi, 3)
        limits = {
            "revolute": '<limit lower="-2.0" upper="1.5" effort="50" velocity="3"/>',
            "continuous": '<limit effort="50" velocity="3"/>',
            "prismatic": '<limit lower="-0.2" upper="0.3" effort="50" velocity="1"/>',
        }[kind]
        joints.append(
            f'<joint name="j{i}" type="{kind}"><parent link="{"base" if i == 1 else f"l{i - 1}"}"/>'
            f'<child link="l{i}"/><origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}" '
            f'rpy="{rpy[0]} {rpy[1]} {rpy[2]}"/><axis xyz="{axis[0]} {axis[1]} {axis[2]}"/>'
            f"{limits}</joint>"
        )
    return f'<?xml version="1.0"?><robot name="random{seed}">{"".join(links + joints)}</robot>'


@pytest.fixture(scope="module")
def random_urdf(tmp_path_factory):
    path = tmp_path_factory.mktemp("random") / "random.urdf"
    path.write_text(random_robot_urdf(3))
    return path


@pytest.fixture(scope="module")
def random_robot(random_urdf):
    return load_robot(random_urdf)


@pytest.fixture(scope="module")
def skewed_robot(random_urdf):
    """The random robot with a nominal model that is not a multiple of the true one."""
    return load_robot(random_urdf, uncertainty=Uncertainty(mass_scale={"l2": 0.7, "l3": 1.3}))


def dense_eigenvalues(robot, samples: int, seed: int) -> np.ndarray:
    lower, upper = sampling_box(robot)
    qs = np.random.default_rng(seed).uniform(lower, upper, (samples, robot.nv))
    return np.linalg.eigvalsh(np.array([robot.mass_matrix(q) for q in qs]))


# -- the representation --------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["paper_2dof", "ur5", "random"])
def test_trigonometric_polynomial_reproduces_crba(name, random_robot):
    robot = random_robot if name == "random" else cached_robot(name)
    poly = robot_inertia_polynomial(robot)
    lower, upper = sampling_box(robot)  # base joints free: M must not depend on them
    qs = np.random.default_rng(11).uniform(lower, upper, (40, robot.nv))
    crba = np.array([robot.mass_matrix(q) for q in qs])
    fitted = poly.matrices(poly.to_internal(qs))
    assert np.abs(fitted - crba).max() <= 1e-10 * np.abs(crba).max()
    assert poly.grid_points == 5 ** sum(k == "angle" for k in poly.kinds) * 3 ** sum(
        k == "linear" for k in poly.kinds
    )


def test_random_robot_has_the_joint_kinds_the_test_needs(random_robot):
    kinds = [j.kind for j in random_robot.joints]
    assert kinds == ["revolute", "continuous", "prismatic", "revolute"]
    assert random_robot.joints[0].attached_to_base
    assert robot_inertia_polynomial(random_robot).kinds == ("angle", "linear", "angle")


def test_box_radii_bound_the_change_of_M(random_robot):
    poly = robot_inertia_polynomial(random_robot)
    lo, hi = poly.box()
    rng = np.random.default_rng(5)
    centre = rng.uniform(lo, hi, (30, poly.d))
    half = rng.uniform(0.0, 0.5, (30, poly.d)) * (hi - lo)
    e = poly.expand(centre, half)
    for _ in range(10):
        t = rng.uniform(-1, 1, centre.shape) * half
        t[::3] = np.sign(t[::3]) * half[::3]  # vertices too
        m = poly.matrices(centre + t)
        assert np.all(np.abs(m - e.value) <= e.radius0 + 1e-12)
        linear = np.einsum("bkij,bk->bij", e.gradient, t)
        assert np.all(np.abs(m - e.value - linear) <= e.radius2 + 1e-12)
    h = 1e-6
    for k in range(poly.d):
        step = np.zeros(poly.d)
        step[k] = h
        numeric = (poly.matrices(centre + step) - poly.matrices(centre - step)) / (2 * h)
        assert np.allclose(numeric, e.gradient[:, k], atol=1e-6)


@pytest.mark.parametrize("shift", [0.0, 0.1])
def test_box_bounds_lie_below_every_value_in_the_box(skewed_robot, shift):
    """The rigorous core: on random sub-boxes no sampled point beats its bound."""
    poly = robot_inertia_polynomial(skewed_robot)
    nominal = robot_inertia_polynomial(skewed_robot, nominal=True)
    objectives = [
        _Eigen(poly, 1.0),
        _Eigen(poly, -1.0),
        _GeneralisedEigen(poly, nominal, 0.7 + shift, 1.0),
        _GeneralisedEigen(poly, nominal, 1.3 - shift, -1.0),
        _ModelError(poly, poly.difference(nominal), 0.2 + shift),
    ]
    lo, hi = poly.box()
    rng = np.random.default_rng(8)
    for width in (0.3, 0.05, 0.01):
        centre = rng.uniform(lo, hi, (20, poly.d))
        half = np.full((20, poly.d), width) * (hi - lo) / 2
        points = centre[:, None] + rng.uniform(-1, 1, (20, 50, poly.d)) * half[:, None]
        for objective in objectives:
            lower = objective.bound(centre, half).lower
            values = objective.values(points.reshape(-1, poly.d)).reshape(20, 50)
            assert np.all(lower <= values.min(axis=1))


def _fake_mass(extra):
    """M = diag(2 + 0.5 b + 0.3 b^2 + 0.1 cos 2c + 0.2 sin c, 1, 1) + ``extra(q)`` on M_00."""

    def mass(q):
        out = np.zeros((len(q), 3, 3))
        b, c = q[:, 1], q[:, 2]
        out[:, 0, 0] = 2 + 0.5 * b + 0.3 * b**2 + 0.1 * np.cos(2 * c) + 0.2 * np.sin(c) + extra(q)
        out[:, 1, 1] = out[:, 2, 2] = 1.0
        return out

    return mass


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        (lambda q: 0.01 * np.cos(3 * q[:, 2]), r"degree <= 2 in cos, sin of joint 'c'"),
        (lambda q: 0.01 * q[:, 1] ** 3, r"degree <= 2 in joint 'b' \(prismatic\)"),
        (lambda q: 0.01 * np.sin(q[:, 0]), r"changes with joint 'a'.*held fixed"),
    ],
)
def test_a_model_that_is_not_a_trigonometric_polynomial_is_refused(extra, match):
    kinds, names = ["revolute", "prismatic", "revolute"], ["a", "b", "c"]
    lower, upper = np.array([0.0, -0.5, -1.0]), np.array([0.0, 0.5, 2.0])
    check_lower, check_upper = np.array([-np.pi, -0.5, -1.0]), np.array([np.pi, 0.5, 2.0])
    with pytest.raises(BoundsError, match=match):
        fit_inertia_polynomial(
            _fake_mass(extra), lower, upper, kinds, names, check_lower, check_upper
        )
    exact = fit_inertia_polynomial(
        _fake_mass(lambda q: 0.0), lower, upper, kinds, names, check_lower, check_upper
    )
    assert exact.residual < 1e-14


# -- inertia enclosures --------------------------------------------------------------------------
def test_paper_arm_enclosure_contains_the_closed_form_and_is_narrow(paper_arm):
    c = certify_inertia_bounds(paper_arm)
    eig = np.linalg.eigvalsh(paper_mass_matrix(np.linspace(-np.pi, np.pi, 400001)))
    exact_min, exact_max = eig[:, 0].min(), eig[:, 1].max()
    lo, hi = c.lambda_min_enclosure
    assert lo <= exact_min <= hi
    lo, hi = c.lambda_max_enclosure
    assert lo <= exact_max <= hi
    assert c.converged and c.width <= 1e-3
    # the conservative constants of eqs 25-28 from the enclosure
    assert c.gamma1_certified == pytest.approx(1 / c.lambda_max_enclosure[1])
    assert c.gamma2_certified == pytest.approx(1 / c.lambda_min_enclosure[0])
    assert c.gamma1_certified <= 1 / exact_max and c.gamma2_certified >= 1 / exact_min
    exact_sigma = (1 / exact_min - 1 / exact_max) / (1 / exact_min + 1 / exact_max)
    assert exact_sigma <= c.sigma_certified <= exact_sigma + 2e-3
    assert c.m0 == pytest.approx(2 / (c.gamma1_certified + c.gamma2_certified))


def test_tight_tolerance_on_the_paper_arm(paper_arm):
    c = certify_inertia_bounds(paper_arm, tolerance=1e-7)
    eig = np.linalg.eigvalsh(paper_mass_matrix(np.linspace(-np.pi, np.pi, 400001)))
    assert c.converged and c.width <= 1e-7
    assert c.lambda_min_enclosure[0] <= eig[:, 0].min() <= c.lambda_min_enclosure[1]
    assert c.lambda_max_enclosure[0] <= eig[:, 1].max() <= c.lambda_max_enclosure[1]


@pytest.mark.parametrize(("name", "budget"), [("paper_2dof", 2.0), ("ur5", 1.0), ("random", 3.0)])
def test_enclosure_contains_the_sampled_extremes(name, budget, random_robot):
    robot = random_robot if name == "random" else cached_robot(name)
    sampled = estimate_inertia_bounds(robot, samples=1024)
    c = certify_inertia_bounds(robot, budget=budget, tolerance=1e-4)
    assert 0.0 <= c.lambda_min_enclosure[0] <= sampled.lambda_min  # M is PSD by construction
    assert sampled.lambda_max <= c.lambda_max_enclosure[1]
    eig = dense_eigenvalues(robot, 2000, seed=1)
    assert c.lambda_min_enclosure[0] <= eig[:, 0].min()
    assert eig[:, -1].max() <= c.lambda_max_enclosure[1]
    # the attained ends are real values of M: no sample can beat them by more than the fit
    assert c.lambda_min_enclosure[1] >= c.lambda_min_enclosure[0]
    q = np.array(c.q_lambda_min)
    assert np.linalg.eigvalsh(robot.mass_matrix(q))[0] == pytest.approx(
        c.lambda_min_enclosure[1], abs=2 * c.fit_margin + 1e-12
    )


def test_random_robot_converges_to_a_few_percent(random_robot):
    c = certify_inertia_bounds(random_robot, budget=8.0, tolerance=3e-2)
    assert c.converged and c.width <= 3e-2 and c.open_volume == (0.0, 0.0)


def test_hints_seed_the_incumbent(paper_arm):
    sampled = estimate_inertia_bounds(paper_arm, samples=256)
    c = certify_inertia_bounds(
        paper_arm, budget=0.5, hints=[sampled.q_lambda_min, sampled.q_lambda_max]
    )
    assert c.lambda_min_enclosure[1] <= sampled.lambda_min + c.fit_margin + 1e-12
    assert c.lambda_max_enclosure[0] >= sampled.lambda_max - c.fit_margin - 1e-12


def test_settling_with_the_certified_l(paper_arm):
    c = certify_inertia_bounds(paper_arm)
    gains = SFSMCGains()
    assert c.l_certified == c.gamma1_certified + c.gamma2_certified
    assert settling_bounds(gains, 2, c.l_certified).l == c.l_certified
    json.dumps(jsonable(c.to_dict()))


@pytest.mark.parametrize(("budget", "tolerance"), [(0.0, 1e-3), (1.0, 0.0), (float("nan"), 0.1)])
def test_bad_budget_or_tolerance(paper_arm, budget, tolerance):
    with pytest.raises(BoundsError, match=r"budget|tolerance"):
        certify_inertia_bounds(paper_arm, budget=budget, tolerance=tolerance)


# -- model-error enclosures (the inertia-shaped form) --------------------------------------------
def test_paper_arm_model_error_contains_the_closed_form(paper_arm):
    c = certify_model_error_bounds(paper_arm)
    q2 = np.linspace(-np.pi, np.pi, 20001)
    m, m_hat = paper_mass_matrix(q2), paper_mass_matrix(q2, 0.4, 1.2)
    error = np.eye(2) - m_hat @ np.linalg.inv(m)
    sigma = np.linalg.norm(error, ord=2, axis=(1, 2)).max()
    mu = np.sort(np.linalg.eigvals(np.linalg.solve(m, m_hat)).real, axis=1)
    lam_hat = np.linalg.eigvalsh(m_hat)[:, 1].max()
    assert c.sigma_enclosure[0] <= sigma <= c.sigma_enclosure[1]
    assert c.mu_min_enclosure[0] <= mu[:, 0].min() <= c.mu_min_enclosure[1]
    assert c.mu_max_enclosure[0] <= mu[:, 1].max() <= c.mu_max_enclosure[1]
    assert c.lambda_max_nominal_enclosure[0] <= lam_hat <= c.lambda_max_nominal_enclosure[1]
    assert c.converged and c.width <= 1e-3
    assert c.eigenvalues_in_0_2
    sampled = estimate_model_error_bounds(paper_arm, samples=1024)
    assert sampled.sigma <= c.sigma_certified
    assert c.l_certified <= sampled.l  # conservative: the reaching time can only grow
    gains = SFSMCGains()
    assert settling_bounds(gains, 2, c.l_certified).T_r_rigorous >= settling_bounds(
        gains, 2, sampled.l
    ).T_r_rigorous * (1 - 1e-12)


def test_skewed_nominal_model_error_contains_samples(skewed_robot):
    assert proportional_factor(skewed_robot) is None
    c = certify_model_error_bounds(skewed_robot, budget=3.0, tolerance=1e-2)
    sampled = estimate_model_error_bounds(skewed_robot, samples=512)
    assert sampled.sigma <= c.sigma_enclosure[1]
    assert sampled.lambda_max_nominal <= c.lambda_max_nominal_enclosure[1]
    lower, upper = sampling_box(skewed_robot)
    for q in np.random.default_rng(2).uniform(lower, upper, (200, skewed_robot.nv)):
        m, m_hat = skewed_robot.mass_matrix(q), skewed_robot.mass_matrix(q, nominal=True)
        mu = np.linalg.eigvals(np.linalg.solve(m, m_hat)).real
        assert c.eigenvalue_enclosure[0] <= mu.min() and mu.max() <= c.eigenvalue_enclosure[1]
        sigma = np.linalg.norm(np.eye(4) - m_hat @ np.linalg.inv(m), ord=2)
        assert sigma <= c.sigma_enclosure[1]
    json.dumps(jsonable(c.to_dict()))


@pytest.mark.parametrize("name", ["ur5", "random"])
def test_a_uniform_mass_scale_without_rotors_is_exact(name, random_robot):
    robot = random_robot if name == "random" else cached_robot(name)
    assert proportional_factor(robot) == pytest.approx(0.8, rel=1e-12)
    assert proportional_factor(cached_robot("paper_2dof")) is None  # armature is not scaled
    c = certify_model_error_bounds(robot, budget=0.5)
    assert c.sigma_enclosure == pytest.approx((0.2, 0.2), rel=1e-12) and c.eigenvalues_in_0_2
    lower, upper = sampling_box(robot)
    for q in np.random.default_rng(4).uniform(lower, upper, (20, robot.nv)):
        error = np.eye(robot.nv) - robot.mass_matrix(q, nominal=True) @ np.linalg.inv(
            robot.mass_matrix(q)
        )
        assert np.linalg.norm(error, ord=2) == pytest.approx(0.2, rel=1e-9)
