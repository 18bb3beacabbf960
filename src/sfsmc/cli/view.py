"""``sfsmc view``: a run in the browser (live Meshcat on 127.0.0.1, or one offline HTML file)."""

from __future__ import annotations

import argparse
from pathlib import Path

from .options import positive


def add_parser(verbs) -> None:
    parser = verbs.add_parser(
        "view",
        help="play a run in Meshcat in the browser, or write it as one offline HTML file",
        description="Serve a run directory on 127.0.0.1 and play it (Ctrl-C stops), or with "
        "--html write one self-contained HTML file that plays with no server and no network.",
    )
    parser.add_argument("run_dir", help="a run directory written by sfsmc track or compare")
    parser.add_argument("--html", metavar="FILE", help="write this HTML file instead of serving")
    parser.add_argument("--speed", type=float, default=1.0, help="playback speed (default 1)")
    parser.add_argument("--fps", type=float, default=30.0, help="animation frames per second")
    parser.add_argument("--case", help="which case of a run with variants (default the first)")
    parser.add_argument("--open", action="store_true", help="open the page in the default browser")
    parser.add_argument("--hold", type=float, help="serve for this many seconds (default: Ctrl-C)")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ..viz import export_html, view_run

    positive("speed", args.speed)
    positive("fps", args.fps)
    if args.html:
        path = export_html(
            Path(args.run_dir), Path(args.html), fps=args.fps, speed=args.speed, case=args.case
        )
        print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB)")
        return 0
    view_run(
        Path(args.run_dir),
        speed=args.speed,
        fps=args.fps,
        open_browser=args.open,
        hold=args.hold,
        case=args.case,
    )
    return 0
