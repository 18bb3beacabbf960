"""The SIP of eqs 89-90 checked against a cart-pole built in Pinocchio (not trusted as typed)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from sfsmc.model.plant import InvertedPendulum, Plant
from sfsmc.model.robot import Robot


def pinocchio_cart_pole(cart_mass=1.0, pole_mass=0.1, half_length=0.5, gravity=9.8):
    """A cart on a rail (x) carrying a uniform pole hinged about y, upright along +z."""
    model = pin.Model()
    model.gravity.linear = np.array([0.0, 0.0, -gravity])
    cart = model.addJoint(0, pin.JointModelPX(), pin.SE3.Identity(), "cart")
    model.appendBodyToJoint(
        cart, pin.Inertia(cart_mass, np.zeros(3), np.zeros((3, 3))), pin.SE3.Identity()
    )
    pole = model.addJoint(cart, pin.JointModelRY(), pin.SE3.Identity(), "pole")
    rod = pole_mass * (2 * half_length) ** 2 / 12  # uniform rod about its centre
    model.appendBodyToJoint(
        pole,
        pin.Inertia(pole_mass, np.array([0, 0, half_length]), np.diag([rod, rod, 0])),
        pin.SE3.Identity(),
    )
    return model, model.createData()


@pytest.mark.parametrize(
    "x1, x2, u", [(0.3, 0.5, 2.0), (-1.0, 1.5, -3.0), (0.0, 0.0, 1.0), (1.2, -2.0, 0.5)]
)
def test_f_and_b_match_a_pinocchio_cart_pole(x1, x2, u):
    model, data = pinocchio_cart_pole()
    plant = InvertedPendulum(disturbance=False)
    # eq 90's b > 0: u pushes the cart against the positive tilt direction
    pole_acceleration = pin.aba(
        model, data, np.array([0.0, x1]), np.array([0.0, x2]), np.array([-u, 0.0])
    )[1]
    f, b = plant.f_b(x1, x2)
    assert f + b * u == pytest.approx(pole_acceleration, rel=1e-12, abs=1e-12)


def test_inverse_dynamics_inverts_forward_dynamics():
    plant = InvertedPendulum()
    q, v, u = np.array([0.4]), np.array([-0.7]), np.array([3.0])
    a = plant.forward_dynamics(q, v, u)
    assert plant.inverse_dynamics(q, v, a) == pytest.approx(u)
    assert a[0] == pytest.approx(
        sum(plant.f_b(0.4, -0.7) * np.array([1, 3.0])) + np.sin(4.0) + np.cos(-0.7)
    )


def test_robots_and_the_pendulum_are_plants(paper_arm):
    assert isinstance(InvertedPendulum(), Plant)
    assert isinstance(paper_arm, Plant) and isinstance(paper_arm, Robot)
