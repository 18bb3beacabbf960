"""Only what applies (issue 22): a warning concerns what runs, and every printed line means
something to its user (explained where it would puzzle: "never", 0 s, no limit)."""

from __future__ import annotations

import numpy as np

from sfsmc.cases.metrics import compute_metrics
from sfsmc.cli import main

from ..cases.test_figures import synthetic
from ..conftest import cached_robot


def test_bound_warns_about_the_paper_forms_sigma_only_when_that_form_is_designed(capsys, tmp_path):
    status = main(["bound", "ur5", "--samples", "256"])  # inertia-shaped: the fact, no warning
    out = capsys.readouterr().out
    assert status == 0 and "warning:" not in out
    (fact,) = [line for line in out.splitlines() if line.startswith("  1/(1 - sigma)")]
    assert "amplified 150x in the paper's form; the design is inertia-shaped" in fact
    scenario = tmp_path / "paper_form.toml"
    scenario.write_text(
        'robot = "ur5"\n[controller]\nform = "paper"\ndiscretization = "explicit"\n'
    )
    status = main(["bound", "--scenario", str(scenario), "--samples", "256"])
    out = capsys.readouterr().out
    (warning,) = [line for line in out.splitlines() if line.startswith("warning:")]
    assert status == 0 and "amplified 150x" in warning and "use the inertia-shaped form" in warning


def test_the_metrics_rows_explain_never_zero_and_no_limit(paper_arm):
    run = synthetic(2, steps=400, dt=0.01)
    run.S[:] = 0.5  # S never reaches its band: a ripple the law leaves, said as such
    metrics = compute_metrics(run, paper_arm, start=2.0, delta=0.6, s_tolerance=1e-2)
    rows = dict(metrics.rows())
    (reaching,) = [v for k, v in rows.items() if k.startswith("reaching time")]
    assert reaching.startswith(
        "never: ||S|| still reaches 0.707 rad/s in the last 5 %"
    )  # sqrt(2) 0.5
    (inside,) = [v for k, v in rows.items() if "delta = 0.6" in k]
    assert inside == "0 s (inside from the start)"
    assert rows["peak |commanded tau_i| / URDF effort"] != "[0, 0]"
    never = compute_metrics(run, paper_arm, start=2.0, delta=1e-9)
    (text,) = [v for k, v in dict(never.rows()).items() if "delta = 1e-09" in k]
    assert text.startswith("never (final |e_i| up to ")


def test_a_joint_without_an_effort_limit_says_so():
    ur5 = cached_robot("ur5")
    run = synthetic(6, steps=100, dt=0.01)
    metrics = compute_metrics(run, ur5, start=0.5)
    object.__setattr__(metrics, "peak_effort_ratio", (0.5, 0.0, 0.1, 0.0, 0.0, 0.0))
    assert dict(metrics.rows())["peak |commanded tau_i| / URDF effort"].count("no limit") == 4
    assert np.isfinite(metrics.s_norm_late)
