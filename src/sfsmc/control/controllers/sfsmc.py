"""The singularity-free fixed-time sliding mode controller (SFSMC), eqs 36-44, on n joints.

Two forms share the surface (eq 36), the reaching law (eq 41) and the robust term (eqs 42-44):

* ``paper``: the paper's law with the constant M0 = m0 I of eq 25 and the nominal C0 q_dot + g0
  (one RNEA call a step). Its sigma (eq 28) is the spread of M's eigenvalues, close to 1 on real
  arms (readings item 14), where the robust gain 1/(1 - sigma) explodes.
* ``inertia_shaped``: the nominal model's own M_hat(q), C_hat, g_hat (readings item 14). The
  explicit law is the Slotine-Li form ``tau = M_hat qdd_r + C_hat qd_r + g_hat + tau0 + tau1``
  with ``qd_r = qd_d - C1 F(e) - C2 Sig^beta(e)`` (S = q_dot - qd_r), ``qdd_r = qdd_d - (C1 B(e)
  + beta C2 D^(beta-1)(e)) e_dot``; then ``M_hat S_dot + C_hat S = tau0 + tau1 + rho`` and, with
  M_hat_dot - 2 C_hat skew, eqs 52-58 hold with E = I - M_hat M^-1.

Two discretizations (``discretization``):

* ``explicit``: the law above evaluated at the sample and held (the paper's, eqs 40-44).
* ``implicit`` (readings items 25-28), in both forms, per joint and sample h. With F written
  as an acceleration, F = (K1 sig^nu1 + K2 sig^nu2 + w psi) / m_n (m_n = m0 in the paper's form,
  whose K and w are torques; 1 in the inertia-shaped form, whose K and w are accelerations):

  1. S of eq 36, its e-part C1 f(e) + C2 sig^beta(e) capped at P_i (the joint's URDF velocity
     limit less the reference's speed, 80 %: the surface asks for a feasible speed) and
     a_r = qdd_d - d/dt(e-part) (eq 37, 0 where capped);
  2. the lumped uncertainty of the last sample, d_hat = S - (S_(k-1) + h u_(k-1)) (time-delay
     estimation, Hsia and Gao 1990; ``tde`` 2 extrapolates 2 d_hat_k - d_hat_(k-1));
  3. S+ solving S+ + h F(S+) = S (:func:`sfsmc.control.discretization.implicit_root`: one root, no
     overshoot, S+ = 0 exactly in the band |S| <= h w for unit switching, whatever the gains);
  4. u = (S+ - S)/h - d_hat/h, saturated so that tau stays within the efforts (exactly for
     M0 = m0 I; with M_hat, the nearest correction in M_hat's metric whose torque is in the box);
  5. tau = m0 (a_r + u) + C0 q_dot + g0 (paper; this is eq 40 with tau0 + tau1 = -F(S+) m0) or
     tau = M_hat (a_r + u) + C_hat q_dot + g_hat (computed torque: the nominal loop is S_dot = u,
     element-wise, readings item 14).

  w is eq 44's (divided by m0) in the paper's form and with ``tde = 0``, and in the
  inertia-shaped form with an estimate the peak-held residual of the estimate,
  max(0.99 w, |d_hat - d_used| / h): what the estimate leaves uncompensated, which is what
  eq 44's w must dominate once the estimate is in the loop (in the paper's form
  Lambda = m0 M^-1 is far from I, and a measured w feeds the estimate's (I - Lambda) error
  back into itself: the paper's arm diverges with it).

The law works on one state (n,) or a batch of states (B, n) with the same code: the arithmetic is
:mod:`sfsmc.control.sfsmc_step`' and the nominal model's RNEA, CRBA and Coriolis matrix go through
:class:`sfsmc.model.dynamics.Dynamics`, which batches them. :mod:`sfsmc.control.design` chooses the
form, the discretization's settings and the gains; :meth:`sfsmc.control.design.Design.controller`
builds this class.

Departures from the printed text, each a documented default:
* eq 37 drops the factor beta of d/dt Sig^beta(e); eq 39 needs it (readings item 3), so it is
  kept unless ``paper_literal=True``.
* psi of eq 67 is computed as tanh(rho_w S / 2), element-wise (readings item 7).
* the implicit law's unit switching is the element-wise set-valued sign, not b(S) = S / ||S||
  of eq 43 (the implicit solve needs an element-wise F; -w sum |S_i| <= -w ||S|| in eq 52).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping, Sequence
from dataclasses import fields
from typing import Any

import numpy as np

from ...exceptions import ArgumentError, BoundsError, GainError, ScenarioError
from ...model.dynamics import Dynamics
from ...model.robot import Robot
from ...settings import DISCRETIZATIONS
from .. import sfsmc_step
from ..gains import SFSMCGains
from ..measurement import MeasurementChain
from ..switching import switching_constants
from .controller import Controller, register

FORMS = ("paper", "inertia_shaped")


@register("sfsmc")
class SFSMC(Controller):
    """SFSMC (eqs 36-44) for an n-joint robot, on one state or a batch of states.

    Args:
        robot: Supplies the nominal model (C0, g0, or M_hat, C_hat, g_hat).
        gains: Table 1 gains, every one set (see :func:`sfsmc.control.design.design` for "auto").
        sigma: The bound ||E|| <= sigma of eq 27 for the chosen form; must be < 1.
        form: ``paper`` or ``inertia_shaped`` (module docstring).
        m0: The scalar of M0 = m0 I (eq 25) [kg m^2]; needed by the paper's form.
        paper_literal: Drop the factor beta in eqs 37 and 39, as printed.
        discretization: ``explicit`` (the paper's sampled law) or ``implicit``.
        dt: Sampling period [s] (the implicit law's step h).
        velocity_cap: Implicit law: P_i per joint [rad/s] (inf: none), or None.
        tde: Implicit law: order of the time-delay estimate, 0, 1 or 2.
        effort: Implicit law: the torque box its correction is saturated into [N m] (default
            none).
        measurement: Implicit law: how the measurements it is given lag the state (a delay and
            a velocity estimator, :class:`~sfsmc.control.measurement.MeasurementChain`); its
            expectation and its prediction of today's S follow it (readings items 27, 35).
            Default: the true state.
        step: Implicit law: the largest share of S its reaching law removes in one sample, in
            (0, 1]; 1 (default) is the implicit root itself, deadbeat near S = 0; the
            sampled-loop analysis may choose less (:mod:`sfsmc.control.sampled_loop`).
        tde_filter: Implicit law: time constant [s] of a first-order low-pass on the
            time-delay estimate (0: none), one or per joint, against measurement noise
            (readings items 27, 35).
        slope_filter: Implicit law, tde = 1: time constant [s] of a first-order low-pass on
            the estimate's change per sample, by which the estimate is extrapolated over its
            age (the chain's lag + 1 samples) in the correction and in the predictor of today's
            S (0: none, the estimate held), one or per joint (readings item 38).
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
        discretization: str = "explicit",
        dt: float = 1e-3,
        velocity_cap: Sequence[float] | None = None,
        tde: int = 1,
        effort: Sequence[float] | None = None,
        measurement: MeasurementChain | None = None,
        step: float = 1.0,
        tde_filter: float | Sequence[float] = 0.0,
        slope_filter: float | Sequence[float] = 0.0,
    ) -> None:
        if form not in FORMS:
            raise GainError(f"controller.form = {form!r} is not one of {', '.join(FORMS)}")
        if discretization not in DISCRETIZATIONS:
            raise GainError(
                f"controller.discretization = {discretization!r} is not one of "
                f"{', '.join(DISCRETIZATIONS)}"
            )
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
                    "sfsmc.control.design.design)"
                )
        if gains.switching == "auto":
            raise GainError('gains.switching = "auto" is resolved by sfsmc.control.design.design')
        if tde not in (0, 1, 2):
            raise GainError(f"tde = {tde!r} must be 0, 1 or 2")
        measurement = MeasurementChain() if measurement is None else measurement
        if not isinstance(measurement, MeasurementChain):
            raise GainError(f"measurement = {measurement!r} must be a MeasurementChain")
        if not (isinstance(step, int | float) and 0 < step <= 1):
            raise GainError(f"step = {step!r} must lie in (0, 1] (a share of S per sample)")
        n = robot.nv
        gains.check_joints(n)
        self.robot, self.gains, self.form = robot, gains, form
        self.sigma, self.m0, self.paper_literal = float(sigma), m0, paper_literal
        self.discretization, self.dt, self.tde = discretization, float(dt), tde
        self.measurement, self.step = measurement, float(step)
        self._chain = measurement.packed()
        self.velocity_cap = None if velocity_cap is None else np.asarray(velocity_cap, float)
        self.effort = np.full(n, np.inf) if effort is None else np.asarray(effort, float)
        beta_factor = 1.0 if paper_literal else gains.beta  # readings item 3
        cap = np.full(n, np.inf) if self.velocity_cap is None else self.velocity_cap
        # the kernels' packed parameters (sfsmc.control.sfsmc_step)
        # f of eq 30 has one power alpha and r (the gains'); a prismatic joint's ball scales
        # with its stroke, its K_a, K_b by continuity there (switching_constants)
        c = switching_constants(gains.delta, gains.alpha, gains.r)
        self.joint_delta = gains.delta * np.asarray(robot.joint_scale, dtype=float)
        balls = [
            c if d == c.delta else switching_constants(d, c.alpha, c.r) for d in self.joint_delta
        ]
        surface_gains = np.zeros((sfsmc_step.SURFACE_ROWS, n))
        surface_gains[sfsmc_step.C1_ROW] = gains.vector("c1", n)
        surface_gains[sfsmc_step.C2_ROW] = gains.vector("c2", n)
        surface_gains[sfsmc_step.CAP_ROW] = cap
        surface_gains[sfsmc_step.KA_ROW] = [c.K_a for c in balls]
        surface_gains[sfsmc_step.KB_ROW] = [c.K_b for c in balls]
        surface_gains[sfsmc_step.DELTA_ROW] = self.joint_delta
        surface_gains[sfsmc_step.WRAP_ROW] = np.asarray(robot.continuous, dtype=float)
        self._surface_gains = surface_gains
        self._constants = np.array([c.alpha, c.r, gains.beta, beta_factor])
        try:
            filters = np.array(np.broadcast_to(np.asarray(tde_filter, dtype=float), (n,)))
        except (TypeError, ValueError):
            filters = np.full(n, np.nan)
        if not (np.isfinite(filters).all() and (filters >= 0).all()):
            raise GainError(
                f"tde_filter = {tde_filter!r} must be a time constant >= 0 [s], one or {n}"
            )
        self.tde_filter = tuple(float(f) for f in filters)
        smoothing = np.where(filters == 0, 1.0, dt / (dt + filters))
        try:
            slopes = np.array(np.broadcast_to(np.asarray(slope_filter, dtype=float), (n,)))
        except (TypeError, ValueError):
            slopes = np.full(n, np.nan)
        if not (np.isfinite(slopes).all() and (slopes >= 0).all()):
            raise GainError(
                f"slope_filter = {slope_filter!r} must be a time constant >= 0 [s], one or {n}"
            )
        if (slopes > 0).any() and tde != 1:
            raise GainError(f"slope_filter extrapolates the tde = 1 estimate; tde = {tde}")
        self.slope_filter = tuple(float(f) for f in slopes)
        slope_gain = np.where(slopes == 0, 0.0, dt / (dt + slopes))
        self._joint = np.array(
            [
                gains.vector("k1", n),
                gains.vector("k2", n),
                gains.vector("rho_w", n),
                smoothing,
                slope_gain,
                measurement.slope_predictors(n),
            ]
        )
        params = np.zeros(sfsmc_step.PARAMS)
        params[sfsmc_step.NU1], params[sfsmc_step.NU2] = gains.nu1, gains.nu2
        params[sfsmc_step.A0], params[sfsmc_step.A1] = gains.a0, gains.a1
        params[sfsmc_step.SIGMA], params[sfsmc_step.H], params[sfsmc_step.TDE] = sigma, dt, tde
        params[sfsmc_step.STEP] = step
        params[sfsmc_step.AGE] = measurement.age
        params[sfsmc_step.M0] = m0 if form == "paper" else 0.0
        tanh = gains.switching == "tanh"
        params[sfsmc_step.SWITCHING] = sfsmc_step.TANH if tanh else sfsmc_step.UNIT
        params[sfsmc_step.FORM] = sfsmc_step.PAPER if form == "paper" else sfsmc_step.SHAPED
        # eq 44's w in the paper's form (its Lambda = m0 M^-1 is far from I: a measured w would
        # feed the estimate's (I - Lambda) error back into itself) and without an estimate
        # (tde = 0: no residual to measure), the residual's otherwise
        eq44 = form == "paper" or tde == 0
        params[sfsmc_step.W_MODE] = sfsmc_step.W_EQ44 if eq44 else sfsmc_step.W_RESIDUAL
        self._params = params
        self._unused = np.zeros((n, n))
        self._nominal = Dynamics(robot.nominal_model)
        self.reset()

    GAINS: Mapping[str, Any] = {
        **{f.name: f.default for f in fields(SFSMCGains)},
        "form": "auto",
        "paper_literal": False,
        "discretization": "explicit",
    }

    @classmethod
    def from_values(cls, robot: Robot, values: Mapping[str, Any]) -> SFSMC:
        """The law of :meth:`sfsmc.control.design.Design.law_values` (plain values) on ``robot``."""
        values = dict(values)
        gains = SFSMCGains.from_mapping(values.pop("gains"))
        chain = values.pop("measurement", None)
        measurement = None if chain is None else MeasurementChain.from_dict(chain)
        return cls(robot, gains, measurement=measurement, **values)

    def batched(self, backend: str = "auto", threads: int = 1) -> SFSMC:
        """This law for (B, n) states: a copy with its own nominal-model data and state.

        ``backend`` and ``threads`` choose how batches reach Pinocchio
        (:class:`sfsmc.model.dynamics.Dynamics`). The copy shares nothing mutable with this one, so
        batches may run in threads side by side.
        """
        law = copy.copy(self)
        law._params = self._params.copy()
        law._nominal = Dynamics(self.robot.nominal_model, backend, threads)
        law.reset()
        return law

    def reset(self) -> None:
        self._S = np.zeros(self.robot.nv)
        self._zero = np.zeros(self.robot.nv)
        self._state: np.ndarray | None = None  # the implicit law's, made for the first states
        self._surface_out: np.ndarray | None = None
        self._params[sfsmc_step.STARTED] = 0.0

    def diagnostics(self) -> dict[str, np.ndarray]:
        """``S`` (eq 36); the implicit law also reports ``saturated``: per state, whether the
        effort box bound its correction."""
        out = {"S": self._S}
        if self._state is not None and self._S.ndim == 1:
            out["saturated"] = self._any_saturated  # the kernel's own answer for one state
        elif self._state is not None:
            saturated = np.empty(self._S.size // self.robot.nv, dtype=bool)
            sfsmc_step.any_positive_rows(
                self._state[sfsmc_step.SATURATED], self.robot.nv, saturated
            )
            out["saturated"] = saturated
        return out

    def surface(
        self, q: np.ndarray, v: np.ndarray, reference, out: np.ndarray | None = None
    ) -> np.ndarray:
        """(S, rate, a_r), a (3, B n) array: S of eq 36, the e-part of S_dot, (C1 B(e) + beta
        C2 D^(beta-1)(e)) e_dot (eq 37, readings item 3), and a_r = a_d - rate, for states
        (n,) or (B, n); e = q - q_d, e_dot = v - v_d (eq 9). Written to ``out`` if given."""
        out = np.empty((3, v.size)) if out is None else out
        sfsmc_step.surface(q, v, reference, self._surface_gains, self._constants, out)
        return out

    def _surface_buffer(self, size: int) -> np.ndarray:
        """:meth:`surface`'s (3, size) output, kept between samples (the law only reads it
        within a call; ``_S`` is a copy)."""
        if self._surface_out is None or self._surface_out.shape[1] != size:
            self._surface_out = np.empty((3, size))
        return self._surface_out

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray, reference) -> np.ndarray:
        """tau of eq 40 (explicit) or of the implicit law for states q, v of shape (n,) or
        (B, n) and one reference sample (q_d, v_d, a_d): a tuple, or a (3, n) array.

        Lists of numbers are taken as arrays. A state or reference of the wrong shape, kind
        or with a non-finite entry raises one line naming it (ScenarioError, ArgumentError),
        never Pinocchio's message or a NaN torque.
        """
        n = self.robot.nv
        if not (  # the loop's call: checked in a few attribute reads, converted otherwise
            type(q) is np.ndarray
            and type(v) is np.ndarray
            and q.dtype == np.float64
            and v.dtype == np.float64
            and q.shape == v.shape
            and 0 < q.ndim <= 2
            and q.shape[-1] == n
        ):
            q, v = _states(self.robot, q, v)
        if not isinstance(reference, np.ndarray) or reference.dtype != np.float64:
            reference = _reference(reference, n)
        per_state = reference.shape == (3, v.size) and v.ndim == 2  # (3, B n): the batch loop's
        if (
            reference.shape[0] != 3
            or not (reference.shape[-1] == n or per_state)
            or reference.ndim > 3
        ):
            raise ScenarioError(
                f"reference has shape {reference.shape}; want (q_d, v_d, a_d): (3, {n}), or "
                f"(3, B, {n}) for a batch"
            )
        if reference.ndim == 3:  # (3, B, n): one reference per state
            reference = np.ascontiguousarray(reference.reshape(3, -1))
        surface = self.surface(q, v, reference, self._surface_buffer(v.size))
        config = self.robot.configuration(q) if self.robot.has_continuous_joints else q
        paper = self.form == "paper"
        tau = np.empty(v.shape)
        if self.discretization == "implicit":
            if paper:  # base = m0 a_r + C0 q_dot + g0 (-eta of eq 39)
                zero = self._zero if v.ndim == 1 else np.zeros_like(v)
                nominal, inertia = self._nominal.rnea(config, v, zero), self._unused
            else:  # base = M_hat a_r + C_hat q_dot + g_hat, and M_hat for the box
                a_r = surface[2].reshape(v.shape)
                nominal = self._nominal.rnea(config, v, a_r)
                inertia = self._nominal.crba(config)
            if self._state is None or self._state.shape[1] != v.size:
                self._state = np.zeros((sfsmc_step.state_rows(self._chain), v.size))
                self._params[sfsmc_step.STARTED] = 0.0
            self._any_saturated = sfsmc_step.sfsmc_implicit_torque(
                surface,
                nominal,
                inertia,
                v,
                self._joint,
                self.effort,
                self._params,
                self._chain,
                self._state,
                tau,
            )
            self._params[sfsmc_step.STARTED] = 1.0
        else:
            if paper:  # eta of eq 39 uses C0 q_dot + g0: one RNEA call with zero acceleration
                zero = self._zero if v.ndim == 1 else np.zeros_like(v)
                nominal, coriolis = self._nominal.rnea(config, v, zero), self._unused
            else:  # M_hat a_r + C_hat v_r + g_hat = rnea(q, v, a_r) + C_hat (v_r - v), = -S
                a_r = surface[2].reshape(v.shape)
                nominal = self._nominal.rnea(config, v, a_r)
                coriolis = self._nominal.coriolis(config, v)
            sfsmc_step.sfsmc_torque(  # eqs 39-44, 66-67
                surface, reference[2], nominal, coriolis, v, self._joint, self._params, tau
            )
        self._S = surface[0].reshape(v.shape).copy()
        flat = tau.reshape(-1)
        if not math.isfinite(flat.dot(flat)):  # cheap; a non-finite input is found and named
            try:
                _check_finite(q, v, reference)
            except ScenarioError:
                self.reset()  # the implicit law's memory took the NaN in: start afresh
                raise
        return tau

    def __repr__(self) -> str:
        return (
            f"SFSMC(form={self.form!r}, discretization={self.discretization!r}, "
            f"sigma={self.sigma:.4g}, switching={self.gains.switching!r})"
        )


def _states(robot: Robot, q: Any, v: Any) -> tuple[np.ndarray, np.ndarray]:
    """q and v as float arrays of one shape, (n,) or (B, n), or one line naming the problem."""
    n, arrays = robot.nv, []
    for name, value, unit in (("q", q, "rad"), ("v", v, "rad/s")):
        try:
            array = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ArgumentError(
                f"{robot.name}: {name} = {value!r} must be numbers [{unit}], shape ({n},) or "
                f"(B, {n})"
            ) from None
        if array.ndim not in (1, 2) or array.shape[-1] != n:
            raise ScenarioError(
                f"{robot.name}: {name} has shape {array.shape}; the law wants ({n},) or (B, {n}) "
                f"(nv = {n}: {', '.join(robot.joint_names)})"
            )
        arrays.append(np.ascontiguousarray(array))
    if arrays[0].shape != arrays[1].shape:
        raise ScenarioError(
            f"{robot.name}: q has shape {arrays[0].shape} and v {arrays[1].shape}; they must match"
        )
    return arrays[0], arrays[1]


def _reference(reference: Any, n: int) -> np.ndarray:
    try:
        return np.array(reference, dtype=float)
    except (TypeError, ValueError):
        raise ArgumentError(
            f"reference must be (q_d, v_d, a_d), three arrays of {n} numbers [rad, rad/s, rad/s^2]"
        ) from None


def _check_finite(q: np.ndarray, v: np.ndarray, reference: np.ndarray) -> None:
    """Raise, naming it, on a non-finite state or reference entry (the torque came out NaN)."""
    for name, value in (("q", q), ("v", v), ("reference", reference)):
        if not np.all(np.isfinite(value)):
            raise ScenarioError(
                f"{name} = {np.asarray(value).tolist()} must be finite: the law's torque "
                "would not be"
            )
