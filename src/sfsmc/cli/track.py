"""``sfsmc track``: SFSMC in closed loop on the true plant; metrics, figures, a run directory."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .options import (
    add_plant_option,
    add_robot_options,
    add_sensing_option,
    check_html_beside,
    positive,
    print_run,
    progress_bar,
    robot_options,
    sampling_bar,
    sensing_overrides,
    status_line,
    whole_number,
)


def add_parser(verbs) -> None:
    parser = verbs.add_parser(
        "track",
        help="simulate SFSMC tracking a trajectory; metrics, plots, files",
        description="Simulate the closed loop of SFSMC on the true plant and write "
        "trajectory.npz, summary.json and PNG figures to a new run directory.",
    )
    parser.add_argument(
        "target", help="a scenario (TOML path or bundled name like paper_table2) or a ROBOT"
    )
    parser.add_argument("--out", help="run directory to create (default runs/<name>-<time>)")
    parser.add_argument("--duration", type=float, help="simulated time [s] (default 10)")
    parser.add_argument(
        "--form",
        choices=["auto", "paper", "inertia_shaped"],
        help="SFSMC form (default: the scenario's, else auto)",
    )
    parser.add_argument(
        "--discretization",
        choices=["implicit", "explicit"],
        help="the law's discretization (default: the scenario's, else implicit)",
    )
    parser.add_argument("--rho-w", type=float, help="slope rho_w of the tanh switching (eq 67)")
    parser.add_argument("--samples", type=whole_number, help="joint-space samples for the bounds")
    parser.add_argument("--seed", type=whole_number, help="seed (default: the scenario's, else 0)")
    parser.add_argument("--json", action="store_true", help="print summary.json on stdout")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--view", action="store_true", help="show the motion live in Meshcat")
    parser.add_argument(
        "--html", metavar="FILE", help="also write the run as one offline HTML file"
    )
    add_sensing_option(parser)
    add_plant_option(parser)
    add_robot_options(parser)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ..cases.figure_helper import figure_helper

    positive("samples", args.samples)
    with figure_helper(), status_line(not args.no_progress) as status:  # before the imports
        return _run(args, status)


def _run(args: argparse.Namespace, status) -> int:
    status(f"sfsmc track: loading {args.target}")  # before the imports: they take a second
    from ..cases.plan import build_plan
    from ..cases.rundir import default_run_directory, reserved
    from ..cases.track import track
    from ..simulation.first_use import prepare

    plan = build_plan(
        args.target,
        purpose="track",
        robot_options=robot_options(args),
        duration=args.duration,
        form=args.form,
        seed=args.seed,
        samples=args.samples,
        rho_w=args.rho_w,
        discretization=args.discretization,
        sensing=sensing_overrides(args.sensing),
        plant=args.plant,
    )
    out = Path(args.out) if args.out else default_run_directory(plan.name)
    if args.html:
        check_html_beside(Path(args.html), out)
    if args.html or args.view:
        plan.robot.visual_model()  # every mesh found, before the simulation, not after it
    with reserved(out):  # checked and held before minutes of simulation
        prepare()  # announce what compiles; the plant step builds beside numba's kernels
        viewer = None
        if args.view:
            from ..viz import LiveViewer

            viewer = LiveViewer(plan.robot)
            print(f"sfsmc: live view at {viewer.url}", file=sys.stderr, flush=True)
        try:
            status(f"sfsmc track: designing the law for {plan.robot.name}")
            with sampling_bar(not args.no_progress):
                result = track(
                    plan,
                    progress=None if args.no_progress else progress_bar,
                    wrap=(lambda c: viewer.tap(c, every=33)) if viewer is not None else None,
                )
        finally:
            if viewer is not None:
                viewer.close()
        status(f"sfsmc track: writing {out}/ (trajectory, figures, summary.json)")
        result.write(out)
    if args.html:
        from ..viz import export_html

        status(f"sfsmc track: writing {args.html}")
        export_html(out, Path(args.html))
    status.clear()
    return print_run(result, out, args.json)
