"""Progress (issue 22): in a terminal, what takes seconds says what it does (a status line, the
bounds' sampling bars, the simulation's and certify's bars); without a terminal, or with
--no-progress, nothing of it is written."""

from __future__ import annotations

import fcntl
import os
import pty
import select
import struct
import subprocess
import sys
import termios
import time

import pytest

QUIET_DESIGN = {**os.environ, "SFSMC_DESIGN_CACHE": "0"}  # the sampling runs, so its bars show


def in_a_terminal(argv: list[str], timeout: float = 300.0) -> str:
    """What ``python -m sfsmc.cli ARGV`` writes to a 120-column pseudo-terminal."""
    pid, fd = pty.fork()
    if pid == 0:  # the child: the command on the terminal's stdin, stdout and stderr
        os.execve(sys.executable, [sys.executable, "-m", "sfsmc.cli", *argv], QUIET_DESIGN)
    fcntl.ioctl(fd, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 120, 0, 0))
    chunks, deadline = [], time.monotonic() + timeout
    while time.monotonic() < deadline:
        ready, _, _ = select.select([fd], [], [], 0.5)
        if not ready:
            continue
        try:
            data = os.read(fd, 65536)
        except OSError:  # the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    os.waitpid(pid, 0)
    return b"".join(chunks).decode("utf-8", "replace")


TRACK = ["track", "paper_2dof", "--duration", "3", "--samples", "64", "--seed", "7"]


def test_track_in_a_terminal_says_what_it_does(tmp_path):
    text = in_a_terminal([*TRACK, "--out", str(tmp_path / "run")])
    assert "sfsmc track: loading paper_2dof" in text
    assert "bounds: M(q), true model" in text  # the sampling's bar
    assert "/3000 [" in text and "sample" in text  # the simulation's bar
    assert f"sfsmc track: writing {tmp_path / 'run'}/" in text
    assert "wrote " in text and (tmp_path / "run" / "summary.json").is_file()


def test_bound_and_certify_in_a_terminal_show_their_bars(tmp_path):
    text = in_a_terminal(["bound", "paper_2dof", "--seed", "5"])
    assert "sfsmc bound: loading paper_2dof" in text and "bounds: M(q), true model" in text
    argv = ["certify", "paper_1dof", "--initial-states", "4", "--duration", "0.1"]
    text = in_a_terminal([*argv, "--chunk-size", "2", "--out", str(tmp_path / "c")])
    assert "sfsmc certify: loading paper_1dof" in text and "chunks:" in text and "/2 [" in text


@pytest.mark.parametrize("where", ["terminal, --no-progress", "a pipe"])
def test_no_progress_without_a_terminal_or_when_asked(tmp_path, where):
    argv = [*TRACK, "--out", str(tmp_path / "run")]
    if where == "a pipe":
        done = subprocess.run(
            [sys.executable, "-m", "sfsmc.cli", *argv],
            capture_output=True,
            text=True,
            timeout=300,
            env=QUIET_DESIGN,
            check=False,
        )
        text = done.stdout + done.stderr
    else:
        text = in_a_terminal([*argv, "--no-progress"])
    assert "wrote " in text
    for mark in ("sfsmc track: loading", "bounds:", "sample/s", "\x1b[K", "%|"):
        assert mark not in text, (mark, text[:300])
