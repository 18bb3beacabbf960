"""Options and helpers several verbs share: the robot options, the progress bar, checks."""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
from collections.abc import Callable, Iterator
from pathlib import Path


def whole_number(text: str) -> int:
    """An integer option, also written as 1e6 or 1000.0 (a count too large for memory is then
    refused by the verb in one line naming it, not by argparse as "not an int")."""
    try:
        return int(text)
    except ValueError:
        pass
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if not value.is_integer():
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number")
    return int(value)


class OneLineParser(argparse.ArgumentParser):
    """argparse, with its errors as one line (``sfsmc bound: error: ...``) and exit status 2,
    like every other bad input; ``--help`` shows the usage."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} (see {self.prog} -h)\n")


def add_robot_options(parser: argparse.ArgumentParser) -> None:
    """``--srdf``, ``--lock``, ``--keep``: how the robot is loaded."""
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


def robot_options(args: argparse.Namespace):
    """The :class:`sfsmc.cases.plan.RobotOptions` of the parsed ``--srdf/--lock/--keep``, or
    None."""
    from ..cases.plan import RobotOptions

    if not (args.srdf or args.lock or args.keep):
        return None
    return RobotOptions(
        srdf=args.srdf,
        lock=tuple(args.lock) if args.lock else None,
        keep=tuple(args.keep),
    )


def add_sensing_option(parser: argparse.ArgumentParser) -> None:
    """``--sensing KEY=VALUE,...``: keys of ``[sensing]`` set over the scenario's."""
    parser.add_argument(
        "--sensing",
        metavar="KEY=VALUE,...",
        help="what the controller measures, over the scenario's [sensing]: e.g. "
        "velocity=difference,delay=1,position_noise=5e-5,position_resolution=5.99e-6 "
        "(keys: position_resolution, position_noise, velocity, filter_cutoff, "
        "differentiator_order, differentiator_gain, observer_rate, delay, seed, stream; a list "
        "per joint in brackets)",
    )


def add_plant_option(parser: argparse.ArgumentParser, repeat: bool = False) -> None:
    """``--plant KEY=VALUE,...``: keys of ``[plant]`` set over the scenario's (the plant only)."""
    parser.add_argument(
        "--plant",
        metavar="KEY=VALUE,...",
        action="append" if repeat else "store",
        help="the simulated plant, over the scenario's [plant]: e.g. engine=mujoco or "
        "coulomb_friction=2,viscous_friction=0.5,actuator_lag=0.002,payload=1,"
        "payload_offset=[0,0,0.1] (keys: engine, coulomb_friction, viscous_friction, damping, "
        "armature, actuator_lag, payload, payload_offset, payload_link; a list per joint in "
        "brackets; the law's model never sees them)"
        + ("; repeat it to put the law on several plants side by side" if repeat else ""),
    )


def sensing_overrides(text: str | None) -> dict[str, object] | None:
    """The ``--sensing`` pairs as a table (values read as TOML, else as plain strings)."""
    import tomllib

    from ..exceptions import ScenarioError
    from ..plant_settings import split_pairs

    if text is None:
        return None
    table: dict[str, object] = {}
    for pair in split_pairs(text):
        key, sep, value = pair.partition("=")
        key = key.strip()
        if not sep or not key or not value.strip():
            raise ScenarioError(f"--sensing: '{pair}' is not KEY=VALUE")
        if key in table:
            raise ScenarioError(f"--sensing: '{key}' is given twice")
        try:
            table[key] = tomllib.loads(f"v = {value.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            table[key] = value.strip()
    return table


def positive(name: str, value: int | float | None) -> None:
    """Refuse ``--name`` <= 0 with one line."""
    from ..exceptions import ScenarioError

    if value is not None and not value > 0:
        raise ScenarioError(f"--{name} = {value} must be > 0")


@contextlib.contextmanager
def sampling_bar(enabled: bool) -> Iterator[None]:
    """A progress bar on stderr for the bounds' joint-space sampling (one per pass)."""
    from ..model.bounds import reporting

    if not enabled:
        yield
        return
    from tqdm import tqdm

    bars: dict[str, tqdm] = {}

    def update(done: int, total: int, what: str) -> None:
        bar = bars.get(what)
        if bar is None:
            bar = bars[what] = tqdm(
                total=total,
                desc=f"bounds: {what}",
                unit="q",
                file=sys.stderr,
                leave=False,
                disable=None,
                mininterval=0.5,
            )
        bar.update(done - bar.n)
        if done >= total:
            bar.close()

    try:
        with reporting(update):
            yield
    finally:
        for bar in bars.values():
            bar.close()


class StatusLine:
    """What a command is doing, as one line on a terminal between its progress bars.

    Each call writes over the last (and a progress bar over it); :meth:`clear` erases it. With
    no terminal on stderr, or ``--no-progress``, it writes nothing: a log or a pipe gets only
    the results and the warnings.
    """

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled and sys.stderr.isatty()
        self.shown = False

    def __call__(self, text: str) -> None:
        if not self.enabled:
            return
        import shutil

        width = max(shutil.get_terminal_size().columns - 1, 20)
        sys.stderr.write("\r\x1b[K" + text[:width])
        sys.stderr.flush()
        self.shown = True

    def clear(self) -> None:
        if self.shown:
            sys.stderr.write("\r\x1b[K")
            sys.stderr.flush()
            self.shown = False


@contextlib.contextmanager
def status_line(enabled: bool) -> Iterator[StatusLine]:
    """A :class:`StatusLine`, erased when the block ends (however it ends)."""
    line = StatusLine(enabled)
    try:
        yield line
    finally:
        line.clear()


def progress_bar(label: str, total: int) -> Callable[[int], None]:
    """A tqdm bar on stderr fed the samples done (disabled when stderr is not a terminal)."""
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


def check_html_beside(html: Path, out: Path) -> None:
    """``--html FILE`` checked before any work: a new file in an existing folder, and neither
    the run directory ``--out`` itself nor a file inside it (the run is written whole, the
    HTML beside it)."""
    from ..exceptions import ScenarioError
    from ..viz import check_html_path

    target, run_dir = html.absolute(), out.absolute()
    if target == run_dir:
        raise ScenarioError(f"--html {html} is the run directory --out {out}; give another file")
    if run_dir in target.parents:
        raise ScenarioError(
            f"--html {html} is inside the run directory --out {out}; write it beside the run"
        )
    check_html_path(html)


#: Exit status of a run that ran but did not do what was asked (did not track, diverged).
EXIT_DID_NOT_TRACK = 1


def report_problems(problems: list[tuple[str, str]], failed: bool) -> int:
    """Each problem as one ``sfsmc: warning:`` line on stderr; the exit status."""
    for label, text in problems:
        print(f"sfsmc: warning: [{label}] {text}", file=sys.stderr)
    if failed:
        print("sfsmc: the run did not do what was asked (see the warnings)", file=sys.stderr)
    return EXIT_DID_NOT_TRACK if failed else 0


def print_run(result, out: Path, as_json: bool) -> int:
    """A written run's summary (``--json``: the summary object with ``out``) or its table and
    where it went on stdout, its problems on stderr; the exit status."""
    if as_json:
        from ..cases.serialize import jsonable

        print(json.dumps(jsonable({**result.summary(), "out": str(out)}), indent=2))
    else:
        print(result)
        print(f"wrote {out}/")
    return report_problems(result.problems(), failed=not result.tracked)
