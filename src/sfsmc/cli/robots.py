"""``sfsmc robots``: the robots known by name (robots/ folders and example-robot-data)."""

from __future__ import annotations

import argparse
import json


def add_parser(verbs) -> None:
    parser = verbs.add_parser("robots", help="list the robots known by name")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ..exceptions import SfsmcError
    from ..model.sources import EXAMPLE_ROBOTS, known_robot_names, resolve_robot

    names = known_robot_names()
    if args.json:
        print(json.dumps(names))
        return 0
    for name in names:
        entry = EXAMPLE_ROBOTS.get(name)
        if entry is not None:
            origin, description = "example-robot-data", entry.description
        else:  # a robots/ folder: its robot.toml's description (reading it needs no pinocchio)
            try:
                origin, description = "robots/", resolve_robot(name).description
            except SfsmcError as error:
                origin, description = "robots/", f"(unreadable: {error})"
        print(f"{name:28s} {origin:20s} {description}")
    return 0
