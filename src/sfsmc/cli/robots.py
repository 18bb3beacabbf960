"""``sfsmc robots``: the robots known by name (robots/ folders and example-robot-data)."""

from __future__ import annotations

import argparse
import json


def add_parser(verbs) -> None:
    parser = verbs.add_parser("robots", help="list the robots known by name")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ..robot_sources import EXAMPLE_ROBOTS, known_robot_names

    names = known_robot_names()
    if args.json:
        print(json.dumps(names))
        return 0
    for name in names:
        entry = EXAMPLE_ROBOTS.get(name)
        origin = "example-robot-data" if entry else "robots/"
        print(f"{name:28s} {origin:20s} {entry.description if entry else ''}")
    return 0
