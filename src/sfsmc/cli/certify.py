"""``sfsmc certify``: the fixed-time claim checked over many initial states and plant draws."""

from __future__ import annotations

import argparse
import json

from ..plant_settings import DEFAULT_PLANT_RANGE
from ..settings import DEFAULT_CHUNK_SIZE, DEFAULT_MASS_RANGE
from .options import (
    add_plant_option,
    add_robot_options,
    add_sensing_option,
    report_problems,
    robot_options,
    sampling_bar,
    sensing_overrides,
    status_line,
    whole_number,
)


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``sfsmc certify`` on the CLI's subparsers."""
    parser = subparsers.add_parser(
        "certify",
        help="check the settling time against T_max over many initial states and plants",
        description="Simulate SFSMC from many initial states (and plant draws) and report the "
        "settling times against T_max (paper, rigorous, tight), with a histogram, the worst "
        "case as a scenario for `sfsmc track`, divergence, saturation and throughput.",
    )
    parser.add_argument("target", help="a ROBOT or a SCENARIO (as for `sfsmc track`)")
    parser.add_argument(
        "--initial-states", type=whole_number, required=True, metavar="N", help="initial states"
    )
    parser.add_argument(
        "--uncertainty-draws",
        type=whole_number,
        default=1,
        metavar="K",
        help="true plants (default 1)",
    )
    parser.add_argument("--seed", type=whole_number, default=0, help="sampling seed (default 0)")
    parser.add_argument("--executor", default="local", help="local (default) or dask://HOST:PORT")
    parser.add_argument(
        "--workers", type=whole_number, help="local worker processes (default: cores)"
    )
    parser.add_argument("--out", help="campaign directory (default runs/<name>-certify-<time>)")
    parser.add_argument("--json", action="store_true", help="print summary.json on stdout")
    parser.add_argument("--resume", action="store_true", help="complete the campaign in --out")
    parser.add_argument("--duration", type=float, help="simulated time [s] (default: covers T_max)")
    parser.add_argument(
        "--velocity-range",
        type=float,
        metavar="V",
        help="initial velocities in [-V, V] rad/s or m/s (default: up to each joint's URDF "
        "velocity limit)",
    )
    parser.add_argument(
        "--position-range",
        type=float,
        metavar="R",
        help="initial positions within q_d(0) +- R rad (default: anywhere within the limits)",
    )
    parser.add_argument(
        "--mass-range",
        type=float,
        nargs=2,
        default=DEFAULT_MASS_RANGE,
        metavar=("LOW", "HIGH"),
        help="factor on the true link masses of draws 2..K (default 0.9 1.1)",
    )
    parser.add_argument(
        "--plant-draws",
        type=int,
        default=1,
        metavar="K",
        help="plants with the declared effects drawn (default 1: the plant as declared); "
        "draws 2..K scale each effect of --plant / [plant] by a factor in --plant-range",
    )
    parser.add_argument(
        "--plant-range",
        type=float,
        nargs=2,
        default=DEFAULT_PLANT_RANGE,
        metavar=("LOW", "HIGH"),
        help="factor on each declared plant effect of draws 2..K (default "
        f"{DEFAULT_PLANT_RANGE[0]:g} {DEFAULT_PLANT_RANGE[1]:g}: from none to as declared)",
    )
    parser.add_argument(
        "--chunk-size",
        type=whole_number,
        help=f"runs per chunk (default: the runs shared out among the workers, at most "
        f"{DEFAULT_CHUNK_SIZE})",
    )
    parser.add_argument(
        "--discretization",
        choices=["implicit", "explicit"],
        help="the law's discretization (default: the scenario's, else implicit)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_sensing_option(parser)
    add_plant_option(parser)
    add_robot_options(parser)
    parser.set_defaults(run=run)
    return parser


def run(args: argparse.Namespace) -> int:
    """``sfsmc certify``: run the campaign, print the report (or summary.json)."""
    import sys

    from ..campaign import certify

    bar = None
    progress = None
    if not args.no_progress:
        from tqdm import tqdm

        def progress(done: int, total: int) -> None:
            nonlocal bar
            if bar is None:
                bar = tqdm(
                    total=total,
                    initial=done,
                    desc="chunks",
                    unit="chunk",
                    file=sys.stderr,
                    leave=False,
                    disable=None,
                )
            bar.update(done - bar.n)

    try:
        with status_line(not args.no_progress) as status, sampling_bar(not args.no_progress):
            status(f"sfsmc certify: loading {args.target} and designing the law")
            from ..simulation.first_use import prepare

            prepare(plant_step=False)  # its workers build the plant step under a lock
            report = _certify(args, certify, progress)
    finally:
        if bar is not None:
            bar.close()
    if args.json:
        print(json.dumps(report.summary, indent=2))
    else:
        print(report)
        print(f"wrote {report.out}/")
    return report_problems(
        [("certify", text) for text in report.problems + report.warnings],
        failed=bool(report.problems),
    )


def _certify(args: argparse.Namespace, certify, progress):
    return certify(
        args.target,
        initial_states=args.initial_states,
        uncertainty_draws=args.uncertainty_draws,
        seed=args.seed,
        executor=args.executor,
        workers=args.workers,
        out=args.out,
        resume=args.resume,
        duration=args.duration,
        velocity_range=args.velocity_range,
        position_range=args.position_range,
        mass_range=args.mass_range,
        chunk_size=args.chunk_size,
        robot_options=robot_options(args),
        discretization=args.discretization,
        sensing=sensing_overrides(args.sensing),
        plant=args.plant,
        plant_draws=args.plant_draws,
        plant_range=args.plant_range,
        progress=progress,
    )
