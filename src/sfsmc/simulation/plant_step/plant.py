"""A Pinocchio model handed to the compiled step, and the one call that advances a sample.

:class:`NativePlant` copies what the Articulated-Body Algorithm reads from a ``pin.Model``
(joint kinds and axes, parents, placements, inertias, armature, gravity) into the C++ side,
where :meth:`NativePlant.advance` runs a sample's RK4 steps with one ABA per stage (eq 1).
:func:`native_plant` returns one only when it can be trusted: the library built, every joint a
kind it knows, and its ABA equal to ``pin.aba`` at a test state (bit for bit without unbounded
joints), so an ABI mismatch falls back to Python instead of giving wrong numbers.
"""

from __future__ import annotations

import warnings
import weakref

import numpy as np
import pinocchio as pin

from ...exceptions import SfsmcWarning, SimulationError
from . import build

#: Pinocchio joint models the step rebuilds, in the order of plant_step.cpp's ``Kind``.
JOINT_KINDS = (
    "JointModelRX",
    "JointModelRY",
    "JointModelRZ",
    "JointModelRevoluteUnaligned",
    "JointModelRUBX",
    "JointModelRUBY",
    "JointModelRUBZ",
    "JointModelRevoluteUnboundedUnaligned",
    "JointModelPX",
    "JointModelPY",
    "JointModelPZ",
    "JointModelPrismaticUnaligned",
)

#: Largest |ABA difference| / (1 + |ABA|) accepted when unbounded joints go through cos/sin,
#: whose last bit may differ between numpy and the C library.
UNBOUNDED_TOLERANCE = 1e-12


class NativePlant:
    """The true plant's ABA and RK4 sample in compiled code.

    Args:
        model: The plant's model; its joints must all be of :data:`JOINT_KINDS`.

    Raises:
        build.NativeUnavailable: The library is not available, or a joint kind is unknown.
    """

    def __init__(self, model: pin.Model) -> None:
        self._library = library = build.load()
        arrays = _model_arrays(model)
        self._arrays = arrays  # kept alive while the C++ side is built from them
        handle = library.sfsmc_plant_new(model.njoints, *(a.ctypes.data for a in arrays))
        if not handle:
            reason = library.sfsmc_last_error().decode(errors="replace")
            raise build.NativeUnavailable(f"the compiled step refused the model: {reason}")
        self._handle = handle
        self._finalizer = weakref.finalize(self, library.sfsmc_plant_free, handle)
        self.nv = model.nv
        self.unbounded = model.nq != model.nv

    def set_effects(self, coulomb: np.ndarray, viscous: np.ndarray, lag: np.ndarray) -> None:
        """Apply the plant's effects in every later sample (:mod:`sfsmc.simulation.effects`):
        Coulomb friction F_c [N m] with the stick/slip decision per RK4 step, the viscous
        coefficient F_v + b [N m s/rad], first-order actuator time constants [s] (0: none).
        All zero: the rigid-body step, bit for bit."""
        arrays = [np.ascontiguousarray(x, dtype=float) for x in (coulomb, viscous, lag)]
        for name, array in zip(("coulomb", "viscous", "lag"), arrays, strict=True):
            _check_buffer(name, array, (self.nv,))
        self.actuator = np.zeros(self.nv)  # the actuators' torque state [N m]
        self._effects = (*arrays, self.actuator)
        self._library.sfsmc_plant_effects(self._handle, *(a.ctypes.data for a in self._effects))

    def aba(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """q_ddot = ABA(q, v, tau) at joint positions q (length nv) [rad/s^2 or m/s^2]."""
        q, v, tau = (np.ascontiguousarray(x, dtype=float) for x in (q, v, tau))
        out = np.empty(self.nv)
        self._library.sfsmc_plant_aba(
            self._handle, q.ctypes.data, v.ctypes.data, tau.ctypes.data, out.ctypes.data
        )
        return out

    def advance(self, state: np.ndarray, tau: np.ndarray, d: np.ndarray, substeps: int, h: float):
        """One sample in place: ``state`` (2, nv) (q, then v) under the torques ``tau`` (nv)
        and the disturbance ``d`` at every half step (2 substeps + 1, nv) [N m], by
        ``substeps`` RK4 steps of h seconds."""
        for name, array, shape in (
            ("state", state, (2, self.nv)),
            ("tau", tau, (self.nv,)),
            ("d", d, (2 * substeps + 1, self.nv)),
        ):
            _check_buffer(name, array, shape)
        self._call(
            self._library.sfsmc_plant_advance,
            self._handle,
            state.ctypes.data,
            tau.ctypes.data,
            d.ctypes.data,
            substeps,
            h,
        )

    def bind(self, state: np.ndarray, tau: np.ndarray, d: np.ndarray, substeps: int, h: float):
        """Bind a run's buffers for :meth:`step`: the state (2, nv), the held torque (nv) and
        the disturbance of the whole run (2 substeps K + 1, nv), all C-contiguous float64; the
        plant keeps them alive."""
        _check_buffer("state", state, (2, self.nv))
        _check_buffer("tau", tau, (self.nv,))
        _check_buffer("d", d, (len(d), self.nv))
        if substeps < 1 or (len(d) - 1) % (2 * substeps):
            raise ValueError(f"d has {len(d)} rows: not 2 x {substeps} substeps x K + 1")
        self._bound = (state, tau, d)
        self._library.sfsmc_plant_bind(
            self._handle, state.ctypes.data, tau.ctypes.data, d.ctypes.data, len(d), substeps, h
        )
        function, handle, failed = self._library.sfsmc_plant_step, self._handle, self._failed

        def step(k: int) -> None:  # one Python frame around the C call: the hot path
            if function(handle, k):
                failed()

        self.step = step

    def step(self, k: int) -> None:
        """Sample k to k + 1 on the bound buffers (the loop's hot path: one C call)."""
        raise SimulationError("NativePlant.step before bind()")

    def bind_observer(
        self,
        state: np.ndarray,
        measured: np.ndarray,
        applied: np.ndarray,
        gains,
        h: float,
        modes=None,
    ):
        """Bind the velocity observer's buffers (:class:`sfsmc.simulation.observer.
        JointObserver`, this plant being the nominal model): its state (5, nv), the measured
        positions and the applied torques (nv, written before each call), its gains (5, nv:
        rows l_q, l_v, l_d, l_1, l_2 of each joint), each joint's resonant mode (6, nv; None:
        none) and period h [s]; returns the step ``observe()``, one C call per sample.
        """
        _check_buffer("observer state", state, (5, self.nv))
        _check_buffer("measured", measured, (self.nv,))
        _check_buffer("applied", applied, (self.nv,))
        gains = np.ascontiguousarray(gains, dtype=float)
        _check_buffer("gains", gains, (5, self.nv))
        modes = np.zeros((6, self.nv)) if modes is None else np.ascontiguousarray(modes, float)
        _check_buffer("modes", modes, (6, self.nv))
        library, handle = self._library, self._handle
        self._observer = (state, measured, applied, gains, modes)  # kept alive while bound
        library.sfsmc_observer_bind(
            handle,
            state.ctypes.data,
            measured.ctypes.data,
            applied.ctypes.data,
            gains.ctypes.data,
            modes.ctypes.data,
            h,
        )
        function, failed = library.sfsmc_observer_step, self._failed

        def observe() -> None:
            if function(handle):
                failed()

        return observe

    def bind_run(
        self,
        true_position: np.ndarray,
        noise: np.ndarray | None,
        std: float,
        resolution: float,
        torques: np.ndarray,
        seen: tuple[np.ndarray, np.ndarray],
        delay: int,
    ):
        """Bind one run's loop arrays to the bound observer (after :meth:`bind_observer`):
        the true positions (nv, the plant's state, advanced in place), the run's noise (rows,
        nv standard normals; None if std = 0), the encoder's std and step [rad], the applied
        torques (rows, nv) and what the law sees, (q_seen, v_seen) (rows, nv, row 0 written by
        the caller); returns ``sample(k)``: sample k >= 1's encoder, observer and delay line in
        one C call (``sfsmc_observer_sample``), row k of q_seen and v_seen then final.
        """
        if getattr(self, "_observer", None) is None:
            raise SimulationError("NativePlant.bind_run before bind_observer()")
        rows = len(torques)
        _check_buffer("true positions", true_position, (self.nv,))
        _check_buffer("torques", torques, (rows, self.nv))
        for name, array in zip(("q_seen", "v_seen"), seen, strict=True):
            _check_buffer(name, array, (rows, self.nv))
        if std > 0:
            _check_buffer("noise", noise, (rows, self.nv))
        if delay < 0:
            raise ValueError(f"delay = {delay} must be >= 0 samples")
        noise_address = noise.ctypes.data if std > 0 else None
        library, handle = self._library, self._handle
        self._run = (true_position, noise, torques, seen)  # kept alive while bound
        library.sfsmc_observer_bind_run(
            handle,
            true_position.ctypes.data,
            noise_address,
            std,
            resolution,
            torques.ctypes.data,
            seen[0].ctypes.data,
            seen[1].ctypes.data,
            rows,
            delay,
        )
        function, failed = library.sfsmc_observer_sample, self._failed

        def sample(k: int) -> None:  # one Python frame around the C call: the hot path
            if function(handle, k):
                failed()

        return sample

    def _call(self, function, *args) -> None:
        if function(*args):
            self._failed()

    def _failed(self) -> None:
        reason = self._library.sfsmc_last_error().decode(errors="replace")
        raise SimulationError(f"Pinocchio's ABA failed in the compiled step: {reason}")


def _check_buffer(name: str, array: np.ndarray, shape: tuple[int, ...]) -> None:
    if array.dtype != np.float64 or array.shape != shape or not array.flags.c_contiguous:
        raise ValueError(
            f"{name} must be a C-contiguous float64 array of shape {shape}, "
            f"not {array.dtype} {array.shape}"
        )


def _model_arrays(model: pin.Model) -> tuple[np.ndarray, ...]:
    """The model as plant_step.cpp's sfsmc_plant_new reads it."""
    count = model.njoints
    kinds, parents = np.zeros(count, np.intc), np.zeros(count, np.intc)
    placements, axes, inertias = np.zeros((count, 12)), np.zeros((count, 3)), np.zeros((count, 10))
    for i in range(1, count):
        joint = model.joints[i]
        kind = joint.shortname()
        if kind not in JOINT_KINDS:
            raise build.NativeUnavailable(
                f"joint '{model.names[i]}' is a {kind}, which the compiled step does not rebuild"
            )
        kinds[i], parents[i] = JOINT_KINDS.index(kind), model.parents[i]
        placement = model.jointPlacements[i]
        placements[i, :9], placements[i, 9:] = placement.rotation.reshape(-1), placement.translation
        if kind.endswith("Unaligned"):
            axes[i] = joint.extract().axis
        inertia = model.inertias[i]
        rotational = inertia.inertia
        inertias[i] = [
            inertia.mass,
            *inertia.lever,
            rotational[0, 0],
            rotational[0, 1],
            rotational[1, 1],
            rotational[0, 2],
            rotational[1, 2],
            rotational[2, 2],
        ]
    armature = np.ascontiguousarray(model.armature, dtype=float)
    gravity = np.array(model.gravity.linear, dtype=float)
    return kinds, parents, placements, axes, inertias, armature, gravity


def _agrees_with_pinocchio(plant: NativePlant, model: pin.Model, configuration) -> bool:
    """The compiled ABA against ``pin.aba`` at one state with every term non-zero."""
    n = model.nv
    q = 0.3 + 0.1 * np.arange(n)
    v = 0.5 - 0.2 * np.arange(n)
    tau = 1.0 + 0.7 * np.arange(n)
    expected = pin.aba(model, model.createData(), configuration(q), v, tau)
    got = plant.aba(q, v, tau)
    if not plant.unbounded:
        return bool(np.array_equal(got, expected))
    return bool(np.all(np.abs(got - expected) <= UNBOUNDED_TOLERANCE * (1 + np.abs(expected))))


_reported: set[str] = set()


def native_plant(model: pin.Model, configuration) -> NativePlant | None:
    """The compiled plant of ``model``, or None (then the Python integrator runs).

    ``configuration`` maps joint positions (nv) to Pinocchio's configuration (nq), as
    :meth:`sfsmc.model.robot.Robot.configuration`. A missing compiler or a failed build warns once
    per process; a model with joints the step does not rebuild falls back quietly.
    """
    try:
        plant = NativePlant(model)
    except build.NativeUnavailable as error:
        reason = str(error)
        quiet = reason.startswith(("joint ", "turned off"))
        if not quiet and reason not in _reported:
            _reported.add(reason)
            warnings.warn(
                f"the compiled plant step is unavailable ({reason}); running the Python "
                "integrator: same results, slower",
                SfsmcWarning,
                stacklevel=3,
            )
        return None
    if not _agrees_with_pinocchio(plant, model, configuration):
        reason = "its ABA differs from pin.aba (a Pinocchio or Eigen build mismatch?)"
        if reason not in _reported:
            _reported.add(reason)
            warnings.warn(
                f"the compiled plant step is not used: {reason}; running the Python integrator",
                SfsmcWarning,
                stacklevel=3,
            )
        return None
    return plant
