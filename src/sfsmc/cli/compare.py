"""``sfsmc compare``: several controllers on the same case (Tables 2, 4, 5; Figures 1, 2)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from .options import (
    add_plant_option,
    check_html_beside,
    print_run,
    progress_bar,
    report_problems,
    sampling_bar,
)


def add_parser(verbs) -> None:
    parser = verbs.add_parser(
        "compare",
        help="several controllers on the same case, side by side (Tables 2, 4, 5; Figs 1, 2)",
        description="Run every controller a scenario lists on the same plant, reference, "
        "disturbance and initial state; print the paper's table layout with the published "
        "numbers beside ours and write summary.json and overlay figures.",
    )
    parser.add_argument(
        "scenario",
        help="a comparison scenario (TOML path or bundled name like sip_table4); with --plant, "
        "also a ROBOT or a track scenario, whose law then runs on each plant",
    )
    parser.add_argument("--out", help="directory to create (default runs/<name>-<time>)")
    parser.add_argument("--duration", type=float, help="simulated time [s]")
    parser.add_argument("--json", action="store_true", help="print summary.json on stdout")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument(
        "--html", metavar="FILE", help="also write the first controller's run as offline HTML"
    )
    add_plant_option(parser, repeat=True)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ..cases.figure_helper import figure_helper

    with figure_helper():  # started first: it gets matplotlib ready while the runs compute
        return _run(args)


def _run(args: argparse.Namespace) -> int:
    from ..cases.analyses import run_analysis
    from ..cases.compare import compare, plant_comparison_target
    from ..cases.plan import build_plan
    from ..cases.rundir import default_run_directory, reserved
    from ..cases.scenario import load_scenario
    from ..cases.serialize import jsonable
    from ..exceptions import ScenarioError

    if args.plant and plant_comparison_target(args.scenario):
        return _run_plants(args)
    if not args.plant and _names_a_robot(args.scenario):
        raise ScenarioError(
            f"{args.scenario} is a robot: compare runs a comparison scenario (one with "
            "[[controllers]], e.g. paper_table2), or one law on several plants with --plant "
            f"KEY=VALUE,... (e.g. sfsmc compare {args.scenario} --plant engine=pinocchio "
            "--plant engine=mujoco)"
        )
    scenario = load_scenario(args.scenario)
    if args.plant and len(args.plant) > 1:
        raise ScenarioError(
            f"--plant given {len(args.plant)} times: a comparison scenario runs every "
            "controller on one plant (several plants take a robot or a track scenario)"
        )
    out = Path(args.out) if args.out else default_run_directory(scenario.name)
    if args.html:
        if scenario.analysis or scenario.plant:
            raise ScenarioError(f"--html: {scenario.name} has no robot motion to draw")
        check_html_beside(Path(args.html), out)
    status = 0
    with reserved(out):  # checked and held before the runs
        if scenario.analysis:
            table, payload = run_analysis(scenario, out)
        else:
            plan = build_plan(
                scenario,
                purpose="compare",
                duration=args.duration,
                plant=args.plant[-1] if args.plant else None,
            )
            if args.html:
                plan.robot.visual_model()  # every mesh found, before the runs
            from ..simulation.first_use import prepare

            prepare()
            with sampling_bar(not args.no_progress):
                result = compare(plan, progress=None if args.no_progress else progress_bar)
            result.write(out)
            table, payload = str(result), result.summary()
            status = report_problems(result.problems(), failed=not result.tracked)
    if args.html and not scenario.analysis:
        from ..viz import export_html

        export_html(out, Path(args.html))
    if args.json:
        print(json.dumps(jsonable({**payload, "out": str(out)}), indent=2))
    else:
        print(table)
        print(f"wrote {out}/")
    return status


def _run_plants(args: argparse.Namespace) -> int:
    """``sfsmc compare TARGET --plant A [--plant B ...]``: the target's law on each plant."""
    from ..cases.compare import compare_plants
    from ..cases.plan import build_plan
    from ..cases.rundir import default_run_directory, reserved

    plan = build_plan(args.scenario, purpose="track", duration=args.duration)
    out = Path(args.out) if args.out else default_run_directory(f"{plan.name}-plants")
    if args.html:
        check_html_beside(Path(args.html), out)
    with reserved(out):
        if args.html:
            plan.robot.visual_model()  # every mesh found, before the runs
        with sampling_bar(not args.no_progress):
            result = compare_plants(
                plan, args.plant, progress=None if args.no_progress else progress_bar
            )
        result.write(out)
    if args.html:
        from ..viz import export_html

        export_html(out, Path(args.html))
    return print_run(result, out, args.json)


def _names_a_robot(target: str) -> bool:
    """Whether TARGET is a robot that exists (a URDF or MJCF file, a robot folder, a known
    name): compare without --plant then says what it takes instead of "no such scenario"."""
    from ..cases.plan import classify_target
    from ..model.sources import known_robot_names

    if classify_target(target)[0] != "robot":
        return False
    return Path(target).expanduser().exists() or target in known_robot_names()
