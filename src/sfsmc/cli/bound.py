"""``sfsmc bound``: the constants of the design (gamma1, gamma2, M0, sigma, a0, a1, T_max)."""

from __future__ import annotations

import argparse
import json

from .options import (
    add_robot_options,
    add_sensing_option,
    positive,
    robot_options,
    sampling_bar,
    sensing_overrides,
    status_line,
    whole_number,
)


def add_parser(verbs) -> None:
    parser = verbs.add_parser(
        "bound",
        help="gamma1, gamma2, M0, sigma, a0, a1, Tr, Ts, T_max for a robot",
        description="Estimate the inertia and uncertainty bounds of a robot by sampling its "
        "joint space, design SFSMC for it as `sfsmc track` does, and print the fixed-time "
        "bound T_max.",
    )
    parser.add_argument(
        "robot",
        nargs="?",
        help="URDF path, robot folder, robots/ name or example-robot-data name (ur5, panda...)",
    )
    parser.add_argument("--scenario", help="scenario TOML (robot, uncertainty, disturbance, gains)")
    parser.add_argument("--gains", help="gains TOML (Table 1 keys); default the plan's")
    parser.add_argument(
        "--samples",
        type=whole_number,
        help="joint-space samples of one pass (default: rounds until the extremes converge)",
    )
    parser.add_argument("--seed", type=whole_number, help="sampling seed (default 0)")
    parser.add_argument(
        "--discretization",
        choices=["implicit", "explicit"],
        help="the law's discretization (default: the scenario's, else implicit)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument(
        "--certify-bounds",
        type=float,
        nargs="?",
        const=10.0,
        metavar="BUDGET",
        help="also enclose the inertia eigenvalues over the whole joint box (branch and bound), "
        "at most BUDGET seconds a search (default 10)",
    )
    add_sensing_option(parser)
    add_robot_options(parser)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    positive("samples", args.samples)
    positive("certify-bounds", args.certify_bounds)
    with status_line(not args.no_progress) as status:
        status(f"sfsmc bound: loading {args.robot or args.scenario}")
        from ..cases.bound import bound
        from ..cases.scenario import load_gains
        from ..cases.serialize import jsonable
        from ..exceptions import ScenarioError

        if args.robot is None and args.scenario is None:
            raise ScenarioError("bound needs a ROBOT or --scenario FILE")
        from ..simulation.first_use import prepare

        prepare(plant_step=False)  # the design's implicit roots are numba's
        with sampling_bar(not args.no_progress):
            report = bound(
                args.robot,
                scenario=args.scenario,
                gains=load_gains(args.gains) if args.gains else None,
                gains_source=f"file {args.gains}" if args.gains else None,
                samples=args.samples,
                seed=args.seed,
                robot_options=robot_options(args),
                certify_budget=args.certify_bounds,
                discretization=args.discretization,
                sensing=sensing_overrides(args.sensing),
                status=status,
            )
    print(json.dumps(jsonable(report.to_dict()), indent=2) if args.json else report)
    return 0
