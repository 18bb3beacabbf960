"""``sfsmc view``: a run in the browser (live Meshcat on 127.0.0.1, or one offline HTML file)."""

from __future__ import annotations

import argparse
from pathlib import Path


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
    parser.add_argument(
        "--case",
        metavar="LABEL",
        help="which case or compared controller to play (default the first; the page names it)",
    )
    parser.add_argument("--open", action="store_true", help="open the page in the default browser")
    parser.add_argument("--hold", type=float, help="serve for this many seconds (default: Ctrl-C)")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ..viz import check_html_path, check_playback, export_html, open_run, view_run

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
