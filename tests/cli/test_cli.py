"""`sfsmc bound` end to end, and every kind of bad input as one line and exit status 2."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from sfsmc.cli import main

from ..conftest import cached_robot

pytestmark = pytest.mark.filterwarnings("ignore:.*treated as a full turn")

REQUIRED_KEYS = {
    "robot",
    "nv",
    "joints",
    "gamma1",
    "gamma2",
    "m0",
    "sigma",
    "a0",
    "a1",
    "T_r",
    "T_s",
    "T_max",
    "paper",
    "samples",
    "seed",
}

EXAMPLE_NAMES = [
    "ur3",
    "ur5",
    "ur10",
    "panda",
    "kinova",
    "z1",
    "xarm7",
    "so100",
    "talos_left_arm",
    "double_pendulum",
]


def run(capsys, *argv):
    status = main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


def test_bound_paper_arm_json(capsys):
    status, out, _ = run(capsys, "bound", "paper_2dof", "--json", "--samples", "512")
    report = json.loads(out)
    assert status == 0 and set(report) >= REQUIRED_KEYS
    assert report["nv"] == 2 and report["joints"] == ["joint1", "joint2"]
    assert round(report["paper"]["T_max"], 2) == 4.21  # eqs 46-48 for Table 1's gains
    assert report["paper"]["T_max_rigorous"] > report["paper"]["T_max"]
    # the headline is the law that runs, the implicit one, and the same in every JSON
    assert report["T_max"] == report["implicit"]["T_max"] and report["discretization"] == "implicit"
    assert report["samples"] == 512 and report["seed"] == 0


def test_bound_table_labels_each_reading_and_says_what_t_max_bounds(capsys):
    status, out, _ = run(capsys, "bound", "paper_2dof", "--samples", "256")
    assert status == 0
    for label in (
        "gamma1",
        "gamma2",
        "M0",
        "sigma",
        "a0",
        "a1",
        "T_r",
        "T_s",
        "T_max",
        "paper (eqs 47-48)",
        "rigorous (readings 4)",
        "ideal sliding",
    ):
        assert label in out


@pytest.mark.parametrize("name", EXAMPLE_NAMES)
def test_bound_every_example_robot(capsys, name):
    status, out, _ = run(capsys, "bound", name, "--json", "--samples", "256")
    report = json.loads(out)
    assert status == 0
    assert report["nv"] == cached_robot(name).nv
    assert 0 < report["gamma1"] < report["gamma2"] and 0 < report["sigma"] < 1


def test_bound_warns_about_sigma_on_a_real_arm(capsys):
    status, out, _ = run(capsys, "bound", "ur5", "--samples", "256")
    assert status == 0 and "amplified" in out and "inertia-shaped" in out


def test_bound_urdf_path_and_gains_file(capsys, tmp_path):
    gains = tmp_path / "gains.toml"
    gains.write_text("[gains]\nc1 = 5.0\nc2 = 5.0\n")
    urdf = str(cached_robot("paper_2dof").source.urdf)
    status, out, _ = run(capsys, "bound", urdf, "--gains", str(gains), "--json", "--samples", "64")
    report = json.loads(out)
    assert status == 0 and report["robot"] == "paper_2dof"
    assert report["paper"]["T_s"] == pytest.approx(2 / (5 * 0.3) + 2 / (5 * 0.9))


def test_bound_scenario_sets_uncertainty_and_disturbance(capsys, tmp_path):
    scenario = tmp_path / "s.toml"
    scenario.write_text(
        'robot = "paper_2dof"\n[uncertainty]\nmass_scale = 1.0\n'
        '[disturbance]\nkind = "none"\n[bounds]\nsamples = 128\n'
    )
    status, out, _ = run(capsys, "bound", "--scenario", str(scenario), "--json")
    report = json.loads(out)
    assert status == 0 and report["samples"] == 128
    assert report["G_m"] == pytest.approx(0, abs=1e-12) and report["d_M"] == 0
    assert report["a0"] == pytest.approx(report["sigma"] * report["G_M"])


def test_lock_and_keep_options(capsys):
    status, out, _ = run(
        capsys, "bound", "ur5", "--lock", "wrist_3_joint", "--json", "--samples", "64"
    )
    assert status == 0 and json.loads(out)["nv"] == 5


def test_console_script_prints_one_line_and_no_traceback(tmp_path):
    missing = tmp_path / "nope.urdf"
    result = subprocess.run(
        [sys.executable, "-m", "sfsmc.cli", "bound", str(missing)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0 and "Traceback" not in result.stderr
    assert "nope.urdf" in result.stderr and result.stdout == ""


def test_bound_resolves_auto_reaching_gains(capsys, tmp_path):
    gains = tmp_path / "auto.toml"
    gains.write_text('k1 = "auto"\nk2 = "auto"\n')
    status, out, _ = run(
        capsys,
        "bound",
        "panda",
        "--gains",
        str(gains),
        "--json",
        "--samples",
        "256",
        "--discretization",
        "explicit",  # the caps are the explicit law's
    )
    report = json.loads(out)
    assert status == 0 and "auto for dt = 1 ms" in report["gains_source"]
    k1 = report["gains"]["k1"]
    assert len(k1) == 7 and max(k1) == 5.0 and min(k1) < 1.0  # capped on the light wrist
    assert report["T_r"] > 1.2485 * 1.5  # smallest K enters eq 47


def test_bound_certify_bounds_encloses_the_sampled_extremes(capsys):
    status, out, _ = run(capsys, "bound", "paper_2dof", "--certify-bounds", "5", "--json")
    report = json.loads(out)
    lo, hi = report["lambda_min_enclosure"]
    assert status == 0 and lo <= report["lambda_min"] <= hi and (hi - lo) / hi < 1e-3
    lo, hi = report["lambda_max_enclosure"]
    assert lo <= report["lambda_max"] <= hi and (hi - lo) / hi < 1e-3
    assert report["gamma2_certified"] >= report["gamma2"]
    assert report["gamma1_certified"] <= report["gamma1"]
    assert report["sigma_certified"] >= report["sigma"] > 0
    assert 0 < report["eig_Minv_Mhat_enclosure"][0] <= report["eig_Minv_Mhat_enclosure"][1] < 2
    status, out, _ = run(capsys, "bound", "paper_2dof", "--certify-bounds", "5")
    assert "Certified enclosures" in out and "T_max certified" in out
