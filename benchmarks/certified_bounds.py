"""Width the certified enclosures reach in a time budget, beside the CRBA cost of the fit.

For each robot and budget: the relative width of the enclosures of min lambda_min(M) and
max lambda_max(M) (issue 13, part 2), the boxes bounded, the wall time, the fraction of the
joint box still open, and the fit's CRBA grid with the time those calls alone take in a bare
loop (the Pinocchio floor). Then the model-error enclosures (part 3). Run:
``python benchmarks/certified_bounds.py`` (``--quick``: paper_2dof and ur5 at 10 s only).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # small products: one BLAS thread is faster

import sys

import numpy as np
import pinocchio as pin
from _common import best_of, table

from sfsmc.model.bounds import estimate_inertia_bounds, sampling_box
from sfsmc.model.certified_bounds import (
    certify_inertia_bounds,
    certify_model_error_bounds,
)
from sfsmc.model.inertia_polynomial import robot_inertia_polynomial
from sfsmc.model.robot import load_robot


def crba_floor(robot, calls: int) -> float:
    """Time of ``calls`` bare CRBA calls at random configurations [s]."""
    rng = np.random.default_rng(0)
    lower, upper = sampling_box(robot)
    configs = robot.configuration(rng.uniform(lower, upper, (calls, robot.nv)))
    model, data = robot.model, robot.data

    def loop():
        for config in configs:
            pin.crba(model, data, config)

    return best_of(loop)


def _interval(pair: tuple[float, float]) -> str:
    return f"[{pair[0]:.6g}, {pair[1]:.6g}]"


def _width(pair: tuple[float, float], attained: int) -> float:
    return (pair[1] - pair[0]) / abs(pair[attained])


def _percent(width: float) -> str:
    return f"{100 * width:.3g} %" if np.isfinite(width) else "inf"


def main(cases: list[tuple[str, list[float]]]) -> None:
    inertia_rows, error_rows = [], []
    for name, budgets in cases:
        robot = load_robot(name)
        fit_time = best_of(lambda r=robot: robot_inertia_polynomial(r), repeat=1)
        poly = robot_inertia_polynomial(robot)
        floor = crba_floor(robot, poly.grid_points)
        sampled = estimate_inertia_bounds(robot)
        hints = [sampled.q_lambda_min, sampled.q_lambda_max]
        for budget in budgets:
            c = certify_inertia_bounds(robot, budget=budget, hints=hints, polynomial=poly)
            inertia_rows.append(
                [
                    name,
                    robot.nv,
                    poly.d,
                    f"{budget:g}",
                    _interval(c.lambda_min_enclosure),
                    _interval(c.lambda_max_enclosure),
                    f"{_percent(_width(c.lambda_min_enclosure, 1))} / "
                    f"{_percent(_width(c.lambda_max_enclosure, 0))}",
                    " / ".join(f"{v:.4f}" for v in c.open_volume),
                    c.boxes,
                    f"{c.seconds:.1f}",
                    poly.grid_points,
                    f"{fit_time * 1e3:.0f}",
                    f"{floor * 1e3:.0f}",
                    f"{sampled.lambda_min:.6g} / {sampled.lambda_max:.6g}",
                ]
            )
            print(inertia_rows[-1], flush=True)
        for budget in budgets:
            m = certify_model_error_bounds(robot, budget=budget)
            error_rows.append(
                [
                    name,
                    f"{budget:g}",
                    "exact" if m.proportional is not None else "search",
                    _interval(m.sigma_enclosure),
                    _interval(m.eigenvalue_enclosure),
                    _interval(m.lambda_max_nominal_enclosure),
                    _percent(m.width),
                    m.boxes,
                    f"{m.seconds:.1f}",
                ]
            )
            print(error_rows[-1], flush=True)
    print(f"\ncertified inertia bounds, tolerance 0.1 % (pinocchio {pin.__version__})")
    print(
        table(
            [
                "robot",
                "nv",
                "d",
                "budget s",
                "min lambda_min in",
                "max lambda_max in",
                "width min / max",
                "open volume",
                "boxes",
                "time s",
                "CRBA grid",
                "fit ms",
                "CRBA floor ms",
                "sampled min / max",
            ],
            inertia_rows,
        )
    )
    print("\ncertified model-error bounds (inertia-shaped form), tolerance 0.1 %")
    print(
        table(
            [
                "robot",
                "budget s",
                "sigma",
                "max ||I - M_hat M^-1|| in",
                "eig(M^-1 M_hat) in",
                "max lambda_max(M_hat) in",
                "width",
                "boxes",
                "time s",
            ],
            error_rows,
        )
    )


if __name__ == "__main__":
    if "--quick" in sys.argv:
        main([("paper_2dof", [10.0]), ("ur5", [10.0])])
    else:
        main([("paper_2dof", [10.0]), ("ur5", [10.0, 30.0, 60.0]), ("panda", [10.0, 30.0, 60.0])])
