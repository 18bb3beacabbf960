"""The ``sfsmc`` command line: one verb a job, heavy imports inside each verb.

Every error sfsmc raises on bad input becomes one line on stderr (``sfsmc: error: ...``) and
exit status 2; warnings become ``sfsmc: warning: ...`` lines. Tracebacks are kept for bugs.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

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
        print(json.dumps(_jsonable(report.to_dict()), indent=2))
    else:
        print(report)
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


def _jsonable(value: Any) -> Any:
    """Plain JSON values; non-finite floats become null (JSON has no inf or NaN)."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    if hasattr(value, "item") and not isinstance(value, str):  # numpy scalar
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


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
