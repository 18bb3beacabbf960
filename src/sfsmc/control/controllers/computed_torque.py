"""Computed-torque PD on the nominal model: the classical baseline every user knows.

``tau = M_hat(q) (q_dd_d - Kp e - Kd e_dot) + C_hat(q, q_dot) q_dot + g_hat(q)``, one RNEA call
of the nominal model. Default gains place both poles of each joint's nominal error dynamics at
-10 rad/s (Kp = 100 1/s^2, Kd = 20 1/s). Not a sliding mode controller: no robustness term,
so model error and disturbances show up directly in the tracking error.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import pinocchio as pin

from .controller import Controller, ReferenceSample, positive, register


@register("computed_torque")
class ComputedTorque(Controller):
    """Computed-torque PD on the nominal model."""

    GAINS: Mapping[str, Any] = {"kp": 100.0, "kd": 20.0}

    def __init__(self, robot, *, kp, kd) -> None:
        positive("computed_torque", kp=kp, kd=kd)
        self.robot = robot
        self.kp = np.broadcast_to(np.asarray(kp, float), (robot.nv,)).copy()
        self.kd = np.broadcast_to(np.asarray(kd, float), (robot.nv,)).copy()

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray, reference: ReferenceSample):
        q_d, v_d, a_d = reference
        command = a_d - self.kp * (q - q_d) - self.kd * (v - v_d)
        robot = self.robot
        config = robot.configuration(q)
        return pin.rnea(robot.nominal_model, robot.nominal_data, config, v, command).copy()

    def __repr__(self) -> str:
        return f"ComputedTorque(kp={self.kp.tolist()}, kd={self.kd.tolist()})"
