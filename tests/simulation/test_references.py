"""Tests of sfsmc.simulation.references: analytic derivatives, continuity, eq 73, CSV input,
specs."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from sfsmc.exceptions import MissingFileError, ScenarioError
from sfsmc.simulation.references import (
    CsvReference,
    MinimumJerkSpline,
    PaperExponential,
    Quintic,
    Reference,
    Sinusoid,
    reference_from_spec,
)

H = 1e-6  # finite-difference step [s]


def assert_derivatives(ref: Reference, times: np.ndarray, tol: float = 1e-5) -> None:
    """v_d and a_d agree with central differences of q_d and v_d at every time."""
    q_plus, v_plus, _ = ref.evaluate(times + H)
    q_minus, v_minus, _ = ref.evaluate(times - H)
    _, v, a = ref.evaluate(times)
    scale_v = 1 + np.abs(v).max()
    scale_a = 1 + np.abs(a).max()
    np.testing.assert_allclose(v, (q_plus - q_minus) / (2 * H), rtol=0, atol=tol * scale_v)
    np.testing.assert_allclose(a, (v_plus - v_minus) / (2 * H), rtol=0, atol=tol * scale_a)


def assert_c2_at(ref: Reference, instants: np.ndarray, eps: float = 1e-9) -> None:
    """q_d, v_d and a_d do not jump across each instant."""
    left = ref.evaluate(instants - eps)
    right = ref.evaluate(instants + eps)
    for lhs, rhs in zip(left, right, strict=True):
        np.testing.assert_allclose(lhs, rhs, rtol=0, atol=1e-6)


def near(points: list[float], offsets=(0.0, 1e-4, -1e-4, 1e-2, -1e-2)) -> np.ndarray:
    return np.array(sorted(p + o for p in points for o in offsets))


# --- eq 73 -------------------------------------------------------------------------------------


def test_paper_exponential_eq73_values():
    q, v, a = PaperExponential().evaluate(0.0)
    np.testing.assert_allclose(q, [1.25 - 1.4 + 0.35, 1.25 + 1 - 0.25])  # [0.2, 2.0]
    np.testing.assert_allclose(v, [0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(a, [-1.4 + 16 * 0.35, 1 - 16 * 0.25])
    q, v, a = PaperExponential().evaluate(40.0)
    np.testing.assert_allclose(q, [1.25, 1.25], atol=1e-15)
    np.testing.assert_allclose([v, a], 0.0, atol=1e-15)
    t = 0.7
    expected = [1.25 - 7 / 5 * math.exp(-t) + 7 / 20 * math.exp(-4 * t)]
    expected.append(1.25 + math.exp(-t) - 1 / 4 * math.exp(-4 * t))
    np.testing.assert_allclose(PaperExponential().evaluate(t)[0], expected, rtol=1e-15)


def test_paper_exponential_one_joint_is_first_joint():
    times = np.linspace(0, 5, 11)
    one, two = PaperExponential(joints=1), PaperExponential(joints=2)
    assert one.n == 1 and two.n == 2
    for lhs, rhs in zip(one.evaluate(times), two.evaluate(times), strict=True):
        assert lhs.shape == (11, 1)
        np.testing.assert_allclose(lhs[:, 0], rhs[:, 0], rtol=1e-15, atol=1e-15)
    with pytest.raises(ScenarioError, match="joints = 3"):
        PaperExponential(joints=3)


# --- derivatives and shapes ---------------------------------------------------------------------


def _quintic() -> Quintic:
    return Quintic(start=[0.0, 1.0, -0.5], goal=[1.0, -1.0, -0.5], duration=1.5, t0=0.4)


def _min_jerk() -> MinimumJerkSpline:
    return MinimumJerkSpline(
        times=[0.0, 0.7, 1.5, 3.0], positions=[[0.0, 1.0], [0.8, 0.2], [0.1, -0.4], [0.5, 0.5]]
    )


def _sinusoid() -> Sinusoid:
    return Sinusoid(offset=[0.1, -0.2], amplitude=[0.5, 1.2], frequency=[0.25, 1.3], phase=[0, 1])


REFERENCES = {
    "paper": PaperExponential,
    "paper1": lambda: PaperExponential(joints=1),
    "sinusoid": _sinusoid,
    "quintic": _quintic,
    "minimum_jerk": _min_jerk,
}


@pytest.mark.parametrize("name", REFERENCES)
def test_derivatives_match_finite_differences(name):
    ref = REFERENCES[name]()
    knots = {"quintic": [0.4, 1.9], "minimum_jerk": [0.0, 0.7, 1.5, 3.0]}.get(name, [])
    times = np.concatenate([np.linspace(-1, 4, 101), near(knots)])
    assert_derivatives(ref, times)


@pytest.mark.parametrize("name", REFERENCES)
def test_vectorised_equals_scalar(name):
    ref = REFERENCES[name]()
    times = np.linspace(-0.5, 3.5, 17)
    batch = ref.evaluate(times)
    for k, t in enumerate(times):
        for column, value in zip(batch, ref.evaluate(float(t)), strict=True):
            assert value.shape == (ref.n,)
            np.testing.assert_allclose(column[k], value, rtol=1e-14, atol=1e-14)
    assert all(column.shape == (len(times), ref.n) for column in batch)
    with pytest.raises(ValueError, match="1-D"):
        ref.evaluate(np.zeros((2, 2)))


def test_sinusoid_eq91():
    ref = Sinusoid(offset=0.0, amplitude=1.0, frequency=0.25, phase=0.0)  # sin(0.5 pi t)
    times = np.linspace(0, 4, 9)
    q, v, a = ref.evaluate(times)
    np.testing.assert_allclose(q[:, 0], np.sin(0.5 * np.pi * times), atol=1e-15)
    np.testing.assert_allclose(v[:, 0], 0.5 * np.pi * np.cos(0.5 * np.pi * times), atol=1e-14)
    np.testing.assert_allclose(a[:, 0], -((0.5 * np.pi) ** 2) * q[:, 0], atol=1e-14)


# --- quintic and minimum jerk ------------------------------------------------------------------


def test_quintic_rest_to_rest_and_hold():
    ref = _quintic()
    q, v, a = ref.evaluate(np.array([-3.0, 0.4, 1.9, 10.0]))
    np.testing.assert_array_equal(q[:2], [ref.start, ref.start])
    np.testing.assert_allclose(q[2:], [ref.goal, ref.goal], atol=1e-15)
    np.testing.assert_array_equal(v, 0.0)
    np.testing.assert_allclose(a, 0.0, atol=1e-12)
    q_mid, v_mid, a_mid = ref.evaluate(0.4 + 0.75)
    np.testing.assert_allclose(q_mid, (ref.start + ref.goal) / 2, atol=1e-15)  # symmetric
    np.testing.assert_allclose(v_mid, 1.875 * (ref.goal - ref.start) / 1.5)  # peak 15/8 D/T
    np.testing.assert_allclose(a_mid, 0.0, atol=1e-12)
    assert_c2_at(ref, np.array([0.4, 1.9]))


def test_minimum_jerk_through_waypoints_at_rest():
    ref = _min_jerk()
    q, v, a = ref.evaluate(ref.times)
    np.testing.assert_allclose(q, ref.positions, atol=1e-12)
    np.testing.assert_allclose([v[0], v[-1], a[0], a[-1]], 0.0, atol=1e-10)
    assert_c2_at(ref, ref.times)
    q, v, a = ref.evaluate(np.array([-5.0, 9.0]))  # held outside the span
    np.testing.assert_allclose(q, ref.positions[[0, -1]], atol=1e-12)
    np.testing.assert_array_equal([v, a], 0.0)


def test_minimum_jerk_with_two_waypoints_is_quintic():
    spline = MinimumJerkSpline(times=[0.4, 1.9], positions=[[0.0, 1.0], [1.0, -1.0]])
    quintic = Quintic(start=[0.0, 1.0], goal=[1.0, -1.0], duration=1.5, t0=0.4)
    times = np.linspace(0, 2.5, 51)
    for lhs, rhs in zip(spline.evaluate(times), quintic.evaluate(times), strict=True):
        np.testing.assert_allclose(lhs, rhs, atol=1e-10)


def _jerk_cost(ref: Reference, t_end: float) -> float:
    times = np.linspace(0, t_end, 30001)
    acc = ref.evaluate(times)[2]
    jerk = np.diff(acc, axis=0) / np.diff(times)[:, None]
    return float(np.sum(jerk**2 * np.diff(times)[:, None]))


def test_minimum_jerk_beats_stop_at_every_waypoint():
    """The spline's jerk cost is below that of quintics resting at each via point."""
    ref = _min_jerk()

    class Chain(Reference):
        n = 2

        def _evaluate(self, t):
            k = np.clip(np.searchsorted(ref.times, t) - 1, 0, len(ref.times) - 2)
            out = [np.empty((len(t), 2)) for _ in range(3)]
            for i in range(len(ref.times) - 1):
                seg = Quintic(
                    ref.positions[i],
                    ref.positions[i + 1],
                    ref.times[i + 1] - ref.times[i],
                    ref.times[i],
                )
                rows = k == i
                for o, part in zip(out, seg.evaluate(t[rows]), strict=True):
                    o[rows] = part
            return tuple(out)

    chain = Chain()
    np.testing.assert_allclose(chain.evaluate(ref.times)[0], ref.positions, atol=1e-12)
    assert _jerk_cost(ref, 3.0) < 0.9 * _jerk_cost(chain, 3.0)


def test_constructor_errors_name_the_argument():
    with pytest.raises(ScenarioError, match=r"^Quintic\.duration = 0 must be > 0$"):
        Quintic(start=[0], goal=[1], duration=0)
    with pytest.raises(ScenarioError, match=r"Quintic\.goal has 2 values, start has 1"):
        Quintic(start=[0], goal=[1, 2], duration=1)
    with pytest.raises(ScenarioError, match=r"times\[2\] = 1 must be > times\[1\] = 2"):
        MinimumJerkSpline(times=[0, 2, 1], positions=[0, 1, 2])
    with pytest.raises(ScenarioError, match="positions has 2 waypoints, times has 3"):
        MinimumJerkSpline(times=[0, 1, 2], positions=[[0, 1], [1, 2]])
    with pytest.raises(ScenarioError, match=r"Sinusoid\.frequency = .* must be >= 0"):
        Sinusoid(0, 1, -1, 0)
    with pytest.raises(ScenarioError, match="must be finite"):
        Sinusoid(0, math.nan, 1, 0)


# --- csv ---------------------------------------------------------------------------------------


def _truth(t: np.ndarray):
    q = np.column_stack([np.sin(t), 0.3 * np.cos(0.5 * t) + 0.1 * t])
    v = np.column_stack([np.cos(t), -0.15 * np.sin(0.5 * t) + 0.1 + 0 * t])
    return q, v


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_csv_round_trip(tmp_path):
    t = np.linspace(0, 10, 201)
    q = _truth(t)[0] + 1e-3 * np.random.default_rng(0).standard_normal((len(t), 2))
    lines = ["# sampled reference", "t [s], q_1, q_2"]
    lines += [f"{ti:.6f}, {a:.8f}, {b:.8f}" for ti, (a, b) in zip(t, q, strict=True)]
    ref = CsvReference(_write(tmp_path / "ref.csv", "\n".join(lines) + "\n"))
    assert ref.n == 2 and ref.span == (0.0, 10.0)
    inner = np.linspace(0.5, 9.5, 181)
    q_fit, v_fit, _ = ref.evaluate(inner)
    q_true, v_true = _truth(inner)
    assert np.abs(q_fit - q_true).max() < 3e-3  # noise 1e-3
    assert np.abs(v_fit - v_true).max() < 3e-2
    assert_derivatives(ref, np.concatenate([inner, near([5.0, 5.05])]))  # 5.0, 5.05 are knots
    assert_c2_at(ref, t[1:-1])
    with pytest.raises(ScenarioError, match=r"ref\.csv: t = 10\.5 \[s\] is outside"):
        ref.evaluate(10.5)
    ref.evaluate(10.0 + 1e-12)  # round-off at the end is accepted


def test_csv_smoothing_zero_interpolates(tmp_path):
    rows = "\n".join(f"{t}, {t**2}" for t in range(6))
    ref = CsvReference(_write(tmp_path / "r.csv", "time, q\n" + rows), n=1, smoothing=0.0)
    np.testing.assert_allclose(ref.evaluate(np.arange(6.0))[0][:, 0], np.arange(6.0) ** 2)


GOOD_ROWS = "".join(f"{0.1 * k}, {k}, {2 * k}\n" for k in range(1, 7))

CSV_ERRORS = {
    "header numbers": ("0, 1, 2\n" + GOOD_ROWS, "row 1: expected a header row"),
    "header time": ("x, q1, q2\n" + GOOD_ROWS, "row 1: the first column must be the time"),
    "non increasing": (
        "t, q1, q2\n0, 0, 0\n0.2, 0, 0\n0.1, 0, 0\n" + GOOD_ROWS,
        "row 4: t = 0.1 is not greater than t = 0.2 on row 3",
    ),
    "nan": ("t, q1, q2\n" + GOOD_ROWS + "1.0, nan, 1\n", "row 8, column 'q1': 'nan' is not finite"),
    "text": ("t, q1, q2\n" + GOOD_ROWS + "1.0, 1, abc\n", "row 8, column 'q2': 'abc' is not a"),
    "short row": ("t, q1, q2\n" + GOOD_ROWS + "1.0, 1\n", "row 8: 2 values, expected 3"),
    "columns": ("t, q1, q2, q3\n" + GOOD_ROWS, "row 1: 3 joint columns, expected n = 2"),
    "few rows": ("t, q1, q2\n0, 0, 0\n1, 1, 1\n", "2 data rows, the smoothing spline needs"),
    "empty": ("\n# nothing\n", "empty file"),
}


@pytest.mark.parametrize("case", CSV_ERRORS)
def test_csv_errors_name_file_and_row(tmp_path, case):
    text, message = CSV_ERRORS[case]
    path = _write(tmp_path / f"bad_{case.replace(' ', '_')}.csv", text)
    with pytest.raises(ScenarioError) as info:
        CsvReference(path, n=2 if case == "columns" else None)
    assert str(path) in str(info.value)
    assert message in str(info.value)
    assert "\n" not in str(info.value)


def test_csv_good_rows_are_accepted(tmp_path):
    ref = CsvReference(_write(tmp_path / "ok.csv", "t, q1, q2\n" + GOOD_ROWS), n=2)
    assert ref.n == 2


def test_csv_missing_file(tmp_path):
    path = tmp_path / "nowhere.csv"
    with pytest.raises(MissingFileError, match=r"nowhere\.csv") as info:
        CsvReference(path)
    assert isinstance(info.value, FileNotFoundError)


# --- spec --------------------------------------------------------------------------------------


def test_spec_builds_every_kind(tmp_path):
    _write(tmp_path / "q.csv", "t, q1, q2\n" + GOOD_ROWS)
    specs = {
        "paper": {"kind": "paper"},
        "sinusoid": {"kind": "sinusoid", "amplitude": 0.5, "frequency": [1, 2]},
        "quintic": {"kind": "quintic", "start": 0, "goal": [1, 2], "duration": 2.0, "t0": 1},
        "minimum_jerk": {"kind": "minimum_jerk", "times": [0, 1, 2], "positions": [0, [1, 2], 0]},
        "csv": {"kind": "csv", "file": "q.csv", "smoothing": 0.01},
    }
    types = {"paper": PaperExponential, "sinusoid": Sinusoid, "quintic": Quintic}
    types |= {"minimum_jerk": MinimumJerkSpline, "csv": CsvReference}
    for kind, spec in specs.items():
        ref = reference_from_spec(spec, 2, base_dir=tmp_path)
        assert type(ref) is types[kind] and ref.n == 2
    quintic = reference_from_spec(specs["quintic"], 2)
    np.testing.assert_array_equal(quintic.start, [0, 0])  # scalar broadcast
    spline = reference_from_spec(specs["minimum_jerk"], 2)
    np.testing.assert_allclose(spline.evaluate(1.0)[0], [1, 2])
    assert reference_from_spec({"kind": "paper"}, 1).n == 1


SPEC_ERRORS = [
    (
        {"kind": "quintic", "start": 0, "goal": 1, "duration": -1},
        "reference.duration = -1 must be > 0",
    ),
    (
        {"kind": "quintic", "start": 0, "goal": 1, "duration": 1, "speed": 2},
        "reference.speed is not a key of kind = 'quintic'; accepted keys: kind, start, goal, "
        "duration, t0",
    ),
    ({"kind": "spline"}, "accepted kinds: paper, sinusoid, quintic, minimum_jerk, csv"),
    ({"start": 0}, "reference.kind is missing"),
    (
        {"kind": "quintic", "start": [0, 1, 2], "goal": 1, "duration": 1},
        "reference.start has 3 values, expected n = 2",
    ),
    ({"kind": "quintic", "start": 0, "goal": [0, math.nan], "duration": 1}, "must be finite"),
    ({"kind": "quintic", "start": 0, "goal": 1, "duration": math.inf}, "duration = inf must be"),
    ({"kind": "quintic", "start": 0, "goal": 1, "duration": True}, "must be a number"),
    ({"kind": "quintic", "start": 0, "goal": "1", "duration": 1}, "reference.goal = '1' must be"),
    ({"kind": "quintic", "start": 0, "duration": 1}, "reference.goal is missing"),
    ({"kind": "sinusoid", "amplitude": 1, "frequency": -2}, "reference.frequency = [-2, -2]"),
    ({"kind": "minimum_jerk", "times": [0, 1], "positions": [0]}, "list of 2 waypoints"),
    ({"kind": "minimum_jerk", "times": [0, 1, 1], "positions": [0, 1, 2]}, "times[2] = 1 must be"),
    ({"kind": "minimum_jerk", "times": [0, 1], "positions": [0, [1]]}, "positions[1] has 1 values"),
    ({"kind": "paper", "joints": 2}, "accepted keys: kind"),
    ({"kind": "csv", "file": "a.csv", "smoothing": -1}, "reference.smoothing = -1 must be >= 0"),
]


@pytest.mark.parametrize(("spec", "message"), SPEC_ERRORS)
def test_spec_errors(spec, message):
    with pytest.raises(ScenarioError) as info:
        reference_from_spec(spec, 2)
    assert message in str(info.value)
    assert "\n" not in str(info.value)


def test_spec_paper_needs_one_or_two_joints():
    with pytest.raises(ScenarioError, match="robot has n = 6"):
        reference_from_spec({"kind": "paper"}, 6)


def test_spec_csv_missing_file_relative_to_base_dir(tmp_path):
    with pytest.raises(MissingFileError, match=re.escape(str(tmp_path / "data" / "x.csv"))):
        reference_from_spec({"kind": "csv", "file": "data/x.csv"}, 2, base_dir=tmp_path)
