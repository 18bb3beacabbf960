"""The ``sfsmc`` command line: one verb a job, heavy imports inside each verb.

Every error sfsmc raises on bad input becomes one line on stderr (``sfsmc: error: ...``) and
exit status 2; warnings become ``sfsmc: warning: ...`` lines. Tracebacks are kept for bugs.
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path

EXIT_BAD_INPUT = 2


def _add_robot_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--srdf", help="SRDF with <rotor_params> (default: found beside the URDF)")
    parser.add_argument(
        "--lock",
        action="append",
        metavar="JOINT",
        help="lock this joint (repeatable; default: joints named *finger* or *gripper*)",
    )
    parser.add_argument(
        "--keep",
        action="append",
        default=[],
        metavar="JOINT",
        help="never lock this joint (repeatable)",
    )


def _build_parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = argparse.ArgumentParser(
        prog="sfsmc",
        description="Fixed-time sliding mode control (SFSMC) of robot manipulators.",
    )
    parser.add_argument("--version", action="version", version=f"sfsmc {__version__}")
    verbs = parser.add_subparsers(dest="verb", metavar="COMMAND", required=True)

    bound = verbs.add_parser(
        "bound",
        help="gamma1, gamma2, M0, sigma, a0, a1, Tr, Ts, T_max for a robot",
        description="Estimate the inertia and uncertainty bounds of a robot by sampling its "
        "joint space, and the fixed-time bound T_max for a set of gains.",
    )
    bound.add_argument(
        "robot",
        nargs="?",
        help="URDF path, robot folder, robots/ name or example-robot-data name (ur5, panda...)",
    )
    bound.add_argument("--scenario", help="scenario TOML (robot, uncertainty, disturbance, gains)")
    bound.add_argument("--gains", help="gains TOML (Table 1 keys); default the paper's Table 1")
    bound.add_argument("--samples", type=int, help="joint-space samples (default 4096)")
    bound.add_argument("--seed", type=int, help="sampling seed (default 0)")
    bound.add_argument("--json", action="store_true", help="print one JSON object")
    _add_robot_options(bound)
    bound.set_defaults(run=_run_bound)

    track = verbs.add_parser(
        "track",
        help="simulate SFSMC tracking a trajectory; metrics, plots, files",
        description="Simulate the closed loop of SFSMC on the true plant and write "
        "trajectory.npz, summary.json and PNG figures to a new run directory.",
    )
    track.add_argument(
        "target", help="a scenario (TOML path or bundled name like paper_table2) or a ROBOT"
    )
    track.add_argument("--out", help="run directory to create (default runs/<name>-<time>)")
    track.add_argument("--duration", type=float, help="simulated time [s] (default 10)")
    track.add_argument(
        "--form",
        choices=["auto", "paper", "inertia_shaped"],
        help="SFSMC form (default: the scenario's, else auto)",
    )
    track.add_argument("--rho-w", type=float, help="slope rho_w of the tanh switching (eq 67)")
    track.add_argument("--samples", type=int, help="joint-space samples for the bounds")
    track.add_argument("--seed", type=int, help="seed (default: the scenario's, else 0)")
    track.add_argument("--json", action="store_true", help="print summary.json on stdout")
    track.add_argument("--no-progress", action="store_true", help="no progress bar")
    track.add_argument("--view", action="store_true", help="show the motion live in Meshcat")
    track.add_argument("--html", metavar="FILE", help="also write the run as one offline HTML file")
    track.set_defaults(run=_run_track)

    view = verbs.add_parser(
        "view",
        help="play a run in Meshcat in the browser, or write it as one offline HTML file",
        description="Serve a run directory on 127.0.0.1 and play it (Ctrl-C stops), or with "
        "--html write one self-contained HTML file that plays with no server and no network.",
    )
    view.add_argument("run_dir", help="a run directory written by sfsmc track or compare")
    view.add_argument("--html", metavar="FILE", help="write this HTML file instead of serving")
    view.add_argument("--speed", type=float, default=1.0, help="playback speed (default 1)")
    view.add_argument("--fps", type=float, default=30.0, help="animation frames per second")
    view.add_argument(
        "--case",
        metavar="LABEL",
        help="which case or compared controller to play (default the first; the page names it)",
    )
    view.add_argument("--open", action="store_true", help="open the page in the default browser")
    view.add_argument("--hold", type=float, help="serve for this many seconds (default: Ctrl-C)")
    view.set_defaults(run=_run_view)

    compare = verbs.add_parser(
        "compare",
        help="several controllers on the same case, side by side (Tables 2, 4, 5; Figs 1, 2)",
        description="Run every controller a scenario lists on the same plant, reference, "
        "disturbance and initial state; print the paper's table layout with the published "
        "numbers beside ours and write summary.json and overlay figures.",
    )
    compare.add_argument(
        "scenario", help="a comparison scenario (TOML path or bundled name like sip_table4)"
    )
    compare.add_argument("--out", help="directory to create (default runs/<name>-<time>)")
    compare.add_argument("--duration", type=float, help="simulated time [s]")
    compare.add_argument("--json", action="store_true", help="print summary.json on stdout")
    compare.add_argument("--no-progress", action="store_true", help="no progress bar")
    compare.add_argument(
        "--html", metavar="FILE", help="also write the first controller's run as offline HTML"
    )
    compare.set_defaults(run=_run_compare)

    from .campaign import add_certify_parser

    add_certify_parser(verbs)

    robots = verbs.add_parser("robots", help="list the robots known by name")
    robots.add_argument("--json", action="store_true", help="print one JSON object")
    robots.set_defaults(run=_run_robots)
    return parser


def _positive(name: str, value: int | None) -> None:
    from .exceptions import ScenarioError

    if value is not None and value < 1:
        raise ScenarioError(f"--{name} = {value} must be >= 1")


def _run_bound(args: argparse.Namespace) -> int:
    from .exceptions import ScenarioError
    from .report import bound
    from .robot import load_robot
    from .scenario import load_gains, load_scenario
    from .serialize import jsonable

    _positive("samples", args.samples)
    if args.robot is None and args.scenario is None:
        raise ScenarioError("bound needs a ROBOT or --scenario FILE")
    scenario = load_scenario(args.scenario) if args.scenario else None
    gains = load_gains(args.gains) if args.gains else None
    robot = None
    if args.robot is not None or args.lock or args.keep or args.srdf:
        robot_name = args.robot if args.robot is not None else scenario.robot
        robot = load_robot(
            robot_name,
            srdf=args.srdf or (scenario.srdf if scenario else None),
            gravity=scenario.gravity if scenario else None,
            lock=args.lock if args.lock else (scenario.lock if scenario else None),
            keep=[*args.keep, *(scenario.keep if scenario else ())],
            uncertainty=scenario.uncertainty if scenario else None,
        )
    report = bound(
        robot,
        scenario=scenario,
        gains=gains,
        gains_source=f"file {args.gains}" if args.gains else None,
        samples=args.samples,
        seed=args.seed,
    )
    if args.json:
        print(json.dumps(jsonable(report.to_dict()), indent=2))
    else:
        print(report)
    return 0


def _run_track(args: argparse.Namespace) -> int:
    from .rundir import default_run_directory, refuse_existing
    from .scenario import find_scenario, load_scenario
    from .serialize import jsonable
    from .track import (
        plan_for_robot,
        plan_from_scenario,
        run_plan,
        summary,
        write_run,
    )

    _positive("samples", args.samples)
    scenario_path = find_scenario(args.target)
    if scenario_path is not None:
        plan = plan_from_scenario(load_scenario(scenario_path))
    else:
        plan = plan_for_robot(args.target)
    _apply_overrides(plan, args)
    out = Path(args.out) if args.out else default_run_directory(plan.name)
    refuse_existing(out)  # before minutes of simulation, and again when writing
    if args.html:
        refuse_existing(Path(args.html))  # before minutes of simulation
    viewer = None
    if args.view:
        from .viz import LiveViewer

        viewer = LiveViewer(plan.robot)
        print(f"sfsmc: live view at {viewer.url}", file=sys.stderr, flush=True)
    try:
        outcomes = run_plan(
            plan,
            progress=None if args.no_progress else _progress_bar,
            wrap=(lambda c: viewer.tap(c, every=33)) if viewer is not None else None,
        )
    finally:
        if viewer is not None:
            viewer.close()
    write_run(plan, outcomes, out)
    if args.html:
        from .viz import export_html

        export_html(out, Path(args.html))
    if args.json:
        print(json.dumps(jsonable({**summary(plan, outcomes), "out": str(out)}), indent=2))
    else:
        print(_track_table(plan, outcomes))
        print(f"wrote {out}/")
    return 0


def _apply_overrides(plan, args: argparse.Namespace) -> None:
    from dataclasses import replace

    from .simulate import check_settings

    if args.duration is not None:
        plan.simulation["duration"] = args.duration
    check_settings(plan.simulation["dt"], plan.simulation["substeps"], plan.simulation["duration"])
    if args.form is not None:
        plan.controller["form"] = args.form
    if args.seed is not None:
        plan.seed = args.seed
    if args.samples is not None:
        plan.samples = args.samples
    if args.rho_w is not None:
        plan.cases = [replace(c, gains=replace(c.gains, rho_w=args.rho_w)) for c in plan.cases]
    plan.resolved["overrides"] = {
        k: v
        for k, v in vars(args).items()
        if k in ("duration", "form", "seed", "samples", "rho_w") and v is not None
    }


def _progress_bar(label: str, total: int):
    from tqdm import tqdm

    bar = tqdm(
        total=total,
        desc=label,
        unit="sample",
        file=sys.stderr,
        leave=False,
        disable=None,
        mininterval=0.5,
    )
    done = [0]

    def update(count: int) -> None:
        bar.update(count - done[0])
        done[0] = count
        if count >= total - total % 100:
            bar.close()

    return update


def _track_table(plan, outcomes) -> str:
    first = outcomes[0].design
    lines = [
        f"{plan.name}: {plan.robot.name}, nv = {plan.robot.nv}, "
        f"{plan.simulation['duration']:g} s at dt = {plan.simulation['dt'] * 1e3:g} ms, "
        f"{plan.simulation['substeps']} RK4 substeps",
        f"form: {first.form} ({first.reason})",
    ]
    for o in outcomes:
        d, s = o.design, o.design.settling
        lines += [
            "",
            f"[{o.case.label}]  sigma = {d.sigma:.4g} (1/(1 - sigma) = {1 / (1 - d.sigma):.3g}), "
            f"a0 = {d.a0:.4g}, a1 = {d.a1:.4g} ({d.a0_source})",
            f"  T_max = {s.T_max:.3f} s (paper eqs 46-48), {s.T_max_rigorous:.3f} s (rigorous), "
            f"{s.T_max_tight:.3f} s (tight); T_s = {s.T_s:.3f} s",
        ]
        paper = plan.paper.get(o.case.label, plan.paper) if plan.paper else {}
        for label, value in o.metrics.rows():
            key = "iae" if label.startswith("IAE") else "eci" if label.startswith("ECI (") else None
            published = paper.get(key) if key and isinstance(paper, dict) else None
            extra = f"   (paper: {published:g})" if isinstance(published, int | float) else ""
            lines.append(f"  {label:52s} {value}{extra}")
    lines.append(
        "T_max bounds the time to reach |e_i| <= delta under ideal sliding "
        "(NOTES item 6); inside the ball convergence is asymptotic."
    )
    return "\n".join(lines)


def _run_compare(args: argparse.Namespace) -> int:
    from .analyses import run_analysis
    from .compare import compare_summary, compare_table, plan_compare, run_compare, write_compare
    from .exceptions import ScenarioError
    from .rundir import default_run_directory, refuse_existing
    from .scenario import load_scenario
    from .serialize import jsonable
    from .simulate import check_settings

    scenario = load_scenario(args.scenario)
    out = Path(args.out) if args.out else default_run_directory(scenario.name)
    refuse_existing(out)
    if args.html:
        if scenario.analysis or scenario.plant:
            raise ScenarioError(f"--html: {scenario.name} has no robot motion to draw")
        refuse_existing(Path(args.html))
    if scenario.analysis:
        table, payload = run_analysis(scenario, out)
    else:
        plan = plan_compare(scenario)
        if args.duration is not None:
            plan.simulation["duration"] = args.duration
        sim = plan.simulation
        check_settings(sim["dt"], sim["substeps"], sim["duration"])
        outcomes = run_compare(plan, progress=None if args.no_progress else _progress_bar)
        write_compare(plan, outcomes, out)
        table, payload = compare_table(plan, outcomes), compare_summary(plan, outcomes)
        if args.html:
            from .viz import export_html

            export_html(out, Path(args.html))
    if args.json:
        print(json.dumps(jsonable({**payload, "out": str(out)}), indent=2))
    else:
        print(table)
        print(f"wrote {out}/")
    return 0


def _run_view(args: argparse.Namespace) -> int:
    from .viz import check_html_path, check_playback, export_html, open_run, view_run

    check_playback(args.speed, args.fps)
    if args.html:
        check_html_path(Path(args.html))  # before the run is read
    run = open_run(Path(args.run_dir), args.case)
    if args.html:
        if run.playing():
            print(f"sfsmc view: {run.playing()}")
        path = export_html(run, Path(args.html), fps=args.fps, speed=args.speed)
        print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB)")
        return 0
    view_run(run, speed=args.speed, fps=args.fps, open_browser=args.open, hold=args.hold)
    return 0


def _run_robots(args: argparse.Namespace) -> int:
    from .robots import EXAMPLE_ROBOTS, known_robot_names

    names = known_robot_names()
    if args.json:
        print(json.dumps(names))
    else:
        for name in names:
            entry = EXAMPLE_ROBOTS.get(name)
            origin = "example-robot-data" if entry else "robots/"
            print(f"{name:28s} {origin:20s} {entry.description if entry else ''}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``sfsmc`` console script."""
    from .exceptions import SfsmcError

    parser = _build_parser()
    args = parser.parse_args(argv)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            status = args.run(args)
        except SfsmcError as error:
            _print_warnings(caught)
            print(f"sfsmc: error: {_one_line(error)}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except KeyboardInterrupt:
            print("sfsmc: interrupted", file=sys.stderr)
            return 130
    _print_warnings(caught)
    return status


def _print_warnings(caught: list[warnings.WarningMessage]) -> None:
    from .robot import SfsmcWarning

    seen = set()
    for item in caught:
        if issubclass(item.category, SfsmcWarning) and str(item.message) not in seen:
            seen.add(str(item.message))
            print(f"sfsmc: warning: {_one_line(item.message)}", file=sys.stderr)


def _one_line(message: object) -> str:
    return " ".join(str(message).split())


if __name__ == "__main__":
    sys.exit(main())
