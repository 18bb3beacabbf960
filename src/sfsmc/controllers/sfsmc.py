"""The singularity-free fixed-time sliding mode controller (SFSMC), eqs 36-44, on n joints.

Two forms share the surface (eq 36), the reaching law (eq 41) and the robust term (eqs 42-44):

* ``paper``: the paper's law with the constant M0 = m0 I of eq 25 and the nominal C0 q_dot + g0
  (one RNEA call a step). Its sigma (eq 28) is the spread of M's eigenvalues, close to 1 on real
  arms (readings item 14), where the robust gain 1/(1 - sigma) explodes.
* ``inertia_shaped``: the Slotine-Li form of readings item 14 with the nominal model's own M_hat(q),
  C_hat(q, q_dot), g_hat(q): ``tau = M_hat qdd_r + C_hat qd_r + g_hat + tau0 + tau1`` with
  ``qd_r = qd_d - C1 F(e) - C2 Sig^beta(e)`` (so S = q_dot - qd_r) and
  ``qdd_r = qdd_d - (C1 B(e) + beta C2 D^(beta-1)(e)) e_dot``. Then
  ``M_hat S_dot + C_hat S = tau0 + tau1 + rho`` and, M_hat_dot - 2 C_hat being skew, eqs 52-58
  hold with E = I - M_hat M^-1: its sigma measures the model error only.

The law works on one state (n,) or a batch of states (B, n) with the same code: every term is
element-wise or taken along the last axis, and the nominal model's RNEA and Coriolis matrix go
through :class:`sfsmc.dynamics.Dynamics`, which batches them. :mod:`sfsmc.design` chooses the
form and resolves the gains; :meth:`sfsmc.design.Design.controller` builds this class.

Departures from the printed text, each a documented default:
* eq 37 drops the factor beta of d/dt Sig^beta(e); eq 39 needs it (readings item 3), so it is
  kept unless ``paper_literal=True``.
* psi of eq 67 is computed as tanh(rho_w S / 2), element-wise (readings item 7).
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import fields
from typing import Any

import numpy as np

from .. import kernels
from ..dynamics import Dynamics
from ..exceptions import BoundsError, GainError
from ..gains import SFSMCGains
from ..robot import Robot
from ..switching import switching_constants
from .controller import Controller, DesignContext, check_gains, register

FORMS = ("paper", "inertia_shaped")


@register("sfsmc")
class SFSMC(Controller):
    """SFSMC (eqs 36-44) for an n-joint robot, on one state or a batch of states.

    Args:
        robot: Supplies the nominal model (C0, g0, or M_hat, C_hat, g_hat).
        gains: Table 1 gains, every one set (see :func:`sfsmc.design.design` for "auto").
        sigma: The bound ||E|| <= sigma of eq 27 for the chosen form; must be < 1.
        form: ``paper`` or ``inertia_shaped`` (module docstring).
        m0: The scalar of M0 = m0 I (eq 25) [kg m^2]; needed by the paper's form.
        paper_literal: Drop the factor beta in eqs 37 and 39, as printed.
    """

    def __init__(
        self,
        robot: Robot,
        gains: SFSMCGains,
        *,
        sigma: float,
        form: str = "paper",
        m0: float | None = None,
        paper_literal: bool = False,
    ) -> None:
        if form not in FORMS:
            raise GainError(f"controller.form = {form!r} is not one of {', '.join(FORMS)}")
        if not 0 <= sigma < 1:
            raise BoundsError(
                f"sigma = {sigma:.4g} breaks sigma < 1 (eq 28): the nominal model is too far "
                "from the plant for the robust term of eq 44"
            )
        if form == "paper" and not (m0 is not None and m0 > 0):
            raise GainError(f"m0 = {m0} must be > 0 for the paper's form (eq 25)")
        for name in ("a0", "a1", "k1", "k2", "rho_w"):
            if getattr(gains, name) is None:
                raise GainError(
                    f'gains.{name} must be set ("auto"/"estimate" are resolved by '
                    "sfsmc.design.design)"
                )
        n = robot.nv
        gains.check_joints(n)
        self.robot, self.gains, self.form = robot, gains, form
        self.sigma, self.m0, self.paper_literal = float(sigma), m0, paper_literal
        c = switching_constants(gains.delta, gains.alpha, gains.r)
        beta_factor = 1.0 if paper_literal else gains.beta  # readings item 3
        # the kernels' packed parameters (sfsmc.kernels.surface, sfsmc_torque)
        self._surface_gains = np.array([gains.vector("c1", n), gains.vector("c2", n)])
        self._constants = np.array([c.K_a, c.K_b, c.delta, c.alpha, c.r, gains.beta, beta_factor])
        self._joint = np.array(
            [gains.vector("k1", n), gains.vector("k2", n), gains.vector("rho_w", n)]
        )
        self._params = np.zeros(8)
        self._params[[kernels.NU1, kernels.NU2, kernels.A0, kernels.A1]] = (
            gains.nu1,
            gains.nu2,
            gains.a0,
            gains.a1,
        )
        self._params[kernels.SIGMA] = self.sigma
        self._params[kernels.M0] = m0 if form == "paper" else 0.0
        self._params[kernels.SWITCHING] = (
            kernels.UNIT if gains.switching == "unit" else kernels.TANH
        )
        self._params[kernels.FORM] = kernels.PAPER if form == "paper" else kernels.SHAPED
        self._no_coriolis = np.zeros((n, n))
        self._nominal = Dynamics(robot.nominal_model)
        self.reset()

    GAINS: Mapping[str, Any] = {
        **{f.name: f.default for f in fields(SFSMCGains)},
        "form": "auto",
        "paper_literal": False,
    }

    @classmethod
    def from_spec(cls, spec: Mapping[str, Any], context: DesignContext) -> SFSMC:
        """SFSMC designed by :func:`sfsmc.design.design` for the context's plant; ``form`` and
        ``paper_literal`` sit beside the Table 1 gains in the table."""
        from ..design import design

        gains = check_gains(cls, spec)
        form, literal = gains.pop("form"), gains.pop("paper_literal")
        table = {k: v for k, v in spec.items() if k not in ("form", "paper_literal")}
        return design(
            context.plant,
            SFSMCGains.from_mapping(table, where="sfsmc gains"),
            form=form,
            disturbance_bound=context.disturbance_bound,
            samples=context.samples,
            seed=context.seed,
            refine=context.refine,
            tolerance=context.tolerance,
            budget=context.budget,
            paper_literal=literal,
            dt=context.dt,
        ).controller()

    def batched(self, backend: str = "auto", threads: int = 1) -> SFSMC:
        """This law for (B, n) states: a copy with its own nominal-model data and state.

        ``backend`` and ``threads`` choose how batches reach Pinocchio
        (:class:`sfsmc.dynamics.Dynamics`). The copy shares nothing mutable with this one, so
        batches may run in threads side by side.
        """
        law = copy.copy(self)
        law._nominal = Dynamics(self.robot.nominal_model, backend, threads)
        law.reset()
        return law

    def reset(self) -> None:
        self._S = np.zeros(self.robot.nv)
        self._zero = np.zeros(self.robot.nv)

    def diagnostics(self) -> dict[str, np.ndarray]:
        return {"S": self._S}

    def surface(self, q: np.ndarray, v: np.ndarray, reference) -> np.ndarray:
        """(S, rate, a_r), a (3, B n) array: S of eq 36, the e-part of S_dot, (C1 B(e) + beta
        C2 D^(beta-1)(e)) e_dot (eq 37, readings item 3), and a_r = a_d - rate, for states
        (n,) or (B, n); e = q - q_d, e_dot = v - v_d (eq 9)."""
        out = np.empty((3, v.size))
        kernels.surface(q, v, reference, self._surface_gains, self._constants, out)
        return out

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray, reference) -> np.ndarray:
        """tau of eq 40 for states q, v of shape (n,) or (B, n) and one reference sample
        (q_d, v_d, a_d): a tuple, or the rows of a (3, n) array."""
        if not isinstance(reference, np.ndarray) or reference.dtype != np.float64:
            reference = np.array(reference, dtype=float)
        surface = self.surface(q, v, reference)
        config = self.robot.configuration(q)
        if self.form == "paper":
            # eta of eq 39 uses C0 q_dot + g0: one RNEA call with zero acceleration
            zero = self._zero if v.ndim == 1 else np.zeros_like(v)
            pinocchio_out, coriolis = self._nominal.rnea(config, v, zero), self._no_coriolis
        else:
            # M_hat a_r + C_hat v_r + g_hat = rnea(q, v, a_r) + C_hat (v_r - v), v_r - v = -S
            a_r = surface[2].reshape(v.shape)
            pinocchio_out = self._nominal.rnea(config, v, a_r)
            coriolis = self._nominal.coriolis(config, v)
        tau = np.empty(v.shape)
        kernels.sfsmc_torque(  # eqs 39-44, 66-67
            surface, reference[2], pinocchio_out, coriolis, v, self._joint, self._params, tau
        )
        self._S = surface[0].reshape(v.shape)
        return tau

    def __repr__(self) -> str:
        return (
            f"SFSMC(form={self.form!r}, sigma={self.sigma:.4g}, switching={self.gains.switching!r})"
        )
