"""`sfsmc compare`: the paper's tables, overlay figures, a controller added in a few lines."""

from __future__ import annotations

import json
from typing import ClassVar

import numpy as np
import pytest

from sfsmc.cases.analyses import sliding_dynamics
from sfsmc.cases.compare import compare as run_compare
from sfsmc.cases.plan import build_plan
from sfsmc.cli import main
from sfsmc.control.controllers import CONTROLLERS, Controller, register
from sfsmc.control.switching import sig


def compare(capsys, *argv):
    status = main(["compare", *argv, "--no-progress"])
    out, err = capsys.readouterr()
    return status, out, err


def test_table2_layout_with_the_paper_beside_ours(capsys, tmp_path):
    out = tmp_path / "t2"
    status, stdout, _ = compare(
        capsys, "paper_table2_compare", "--duration", "0.3", "--out", str(out)
    )
    assert status == 0
    for label, published in (
        ("SFSMC", "3.1463e-04"),
        ("ITSMC", "4.2653e-04"),
        ("FTSMC", "6.2688e-04"),
    ):
        row = next(line for line in stdout.splitlines() if line.startswith(label))
        assert published in row
    assert {
        "errors.png",
        "torques.png",
        "positions.png",
        "summary.json",
        "table.txt",
        "trajectory-SFSMC.npz",
    } <= {p.name for p in out.iterdir()}
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["controllers"]) == {"SFSMC", "ITSMC", "FTSMC", "CT-PD"}
    assert summary["controllers"]["SFSMC"]["paper"] == {"iae": 3.1463e-4, "eci": 9.115}


def test_table2_ordering_sfsmc_below_itsmc():
    """The paper's claim against ITSMC holds here (10 s, as the paper's Table 2)."""
    plan = build_plan("paper_table2_compare", purpose="compare", samples=1024)
    plan = plan.replace(controllers=[e for e in plan.controllers if e.label in ("SFSMC", "ITSMC")])
    sfsmc, itsmc = (o.metrics for o in run_compare(plan).outcomes)
    assert sfsmc.iae < itsmc.iae
    assert itsmc.iae == pytest.approx(4.2653e-4, rel=0.2)  # within 20 % of Table 2
    assert sfsmc.iae == pytest.approx(3.1463e-4, rel=0.2)


def test_sip_table4_runs_every_controller():
    outcomes = run_compare("sip_table4", duration=3.0).outcomes
    assert [o.entry.label for o in outcomes] == ["SFSMC", "FFSMC", "NFSMC"]
    for o in outcomes:
        assert o.metrics.iae < 5e-3 and np.all(np.isfinite(o.result.tau))
    # every controller cancels the same exact f, b: the ECI floor is shared
    floors = {round(o.metrics.eci_floor, 9) for o in outcomes}
    assert len(floors) == 1


def test_link1_table5_uses_2_ms_sampling():
    outcomes = run_compare("link1_table5", duration=1.0).outcomes
    assert all(np.allclose(np.diff(o.result.t), 0.002) for o in outcomes)


def test_a_toy_controller_in_a_few_lines(capsys, tmp_path, monkeypatch):
    monkeypatch.setitem(CONTROLLERS, "toy_pd", None)  # undone after the test

    @register("toy_pd")
    class ToyPD(Controller):
        GAINS: ClassVar[dict[str, float]] = {"kp": 50.0, "kd": 10.0}

        def __init__(self, plant, kp, kd):
            self.plant, self.kp, self.kd = plant, kp, kd

        def __call__(self, t, q, v, reference):
            q_d, v_d, _ = reference
            return self.plant.gravity_torque(q) - self.kp * (q - q_d) - self.kd * (v - v_d)

    scenario = tmp_path / "toy.toml"
    scenario.write_text(
        'robot = "paper_2dof"\n[reference]\nkind = "paper"\n[initial_state]\nq = [0.2, 2.0]\n'
        '[[controllers]]\nkind = "toy_pd"\nlabel = "toy"\ngains = { kp = 80.0 }\n'
        '[[controllers]]\nkind = "sfsmc"\nlabel = "SFSMC"\ngains = { form = "paper" }\n'
    )
    status, stdout, _ = compare(
        capsys, str(scenario), "--duration", "0.2", "--out", str(tmp_path / "out")
    )
    assert status == 0 and any(line.startswith("toy") for line in stdout.splitlines())


@pytest.mark.parametrize(
    ("table", "expected"),
    [
        ('kind = "pid"', "unknown controller 'pid' (accepted: computed_torque, ffsmc, ftsmc"),
        ('kind = "ftsmc"\ngains = { kappa = 1 }', "unknown gain 'kappa' (accepted: gamma1"),
        ('kind = "ftsmc"\ncolour = 1', "unknown key 'colour'"),
    ],
)
def test_bad_controller_entries(capsys, tmp_path, table, expected):
    scenario = tmp_path / "bad.toml"
    scenario.write_text(
        f'robot = "paper_2dof"\n[reference]\nkind = "paper"\n[[controllers]]\n{table}\n'
    )
    out = tmp_path / "out"
    status, _, err = compare(capsys, str(scenario), "--out", str(out), "--duration", "0.1")
    assert status == 2 and expected in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()


def test_figure1_and_figure2_scenarios_write_their_plots(capsys, tmp_path):
    for name, figure in (("paper_fig1", "figure1.png"), ("paper_fig2", "figure2.png")):
        status, _, _ = compare(capsys, name, "--out", str(tmp_path / name))
        assert status == 0 and (tmp_path / name / figure).stat().st_size > 10_000
    summary = json.loads((tmp_path / "paper_fig1" / "summary.json").read_text())
    assert summary["k_f"] == pytest.approx(2.24006, abs=1e-5)
    assert summary["k_f_least"] < summary["k_f"]


def test_sliding_dynamics_keep_each_surface_at_zero():
    e = np.linspace(-1.0, 1.0, 41)
    e = e[e != 0]
    ffsmc = sliding_dynamics("ffsmc", {"k1": 1.0, "k2": 1.0, "a1": 1.1, "a2": 1.5})
    e_dot = np.array([ffsmc(x) for x in e])
    surface = sig(e, 1.1) + 1.5 / 2.0 * sig(e_dot + sig(e, 1.1), 2 - 1 / 1.5)  # eq 65
    assert np.allclose(surface, 0, atol=1e-12)
    nfsmc = sliding_dynamics("nfsmc", {})
    kappa = 1 / (np.abs(e) ** (2.5 - 2 / 3) + 1)
    e_dot = np.array([nfsmc(x) for x in e])
    assert np.allclose(e + sig(kappa * e_dot, 1.5), 0, atol=1e-12)  # eq 63
