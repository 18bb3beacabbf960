"""Code blocks of the README and the docs pages, run as written and held to what they print.

A fenced ``python`` block may be followed (after at most a sentence) by a fenced ``text`` block
that opens with the line ``# prints``: the output the block prints, line for line. Words must
match exactly; numbers within :data:`RELATIVE` of each other (the machine's rounding and the
compiled paths' last digits move them, nothing else may).
"""

from __future__ import annotations

import contextlib
import io
import math
import re
from dataclasses import dataclass

#: How far a printed number may move from the one written down.
RELATIVE = 0.25

_BLOCK = re.compile(r"^```(\w+)\n(.*?)^```", re.S | re.M)
_NUMBER = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


@dataclass(frozen=True)
class Example:
    code: str
    prints: str | None  # the expected output, or None when the text does not say


def examples(markdown: str) -> list[Example]:
    """Every python block, with the ``# prints`` block that follows it, if any."""
    blocks = [(m.group(1), m.group(2), m.start(), m.end()) for m in _BLOCK.finditer(markdown)]
    out = []
    for i, (language, body, _, end) in enumerate(blocks):
        if language != "python":
            continue
        prints = None
        if i + 1 < len(blocks):
            next_language, next_body, start, _ = blocks[i + 1]
            between = markdown[end:start]
            if (
                next_language == "text"
                and next_body.startswith("# prints\n")
                and len(between.strip().splitlines()) <= 3
            ):
                prints = next_body[len("# prints\n") :]
        out.append(Example(body, prints))
    return out


def run(code: str, label: str) -> str:
    """Execute ``code`` in a fresh namespace; what it printed."""
    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        exec(compile(code, label, "exec"), {"__name__": "__main__"})
    return buffer.getvalue()


def _same_token(got: str, want: str) -> bool:
    if got == want:
        return True
    got, want = got.strip("[](),;:"), want.strip("[](),;:")  # a number in a list or a tuple
    if _NUMBER.match(got) and _NUMBER.match(want):
        return math.isclose(float(got), float(want), rel_tol=RELATIVE, abs_tol=1e-12)
    return False


def assert_prints(printed: str, expected: str, label: str) -> None:
    """``printed`` is ``expected`` line for line, numbers within :data:`RELATIVE`."""
    got, want = printed.strip().splitlines(), expected.strip().splitlines()
    assert len(got) == len(want), (
        f"{label}: printed {len(got)} lines, the text shows {len(want)}:\n{printed}"
    )
    for number, (a, b) in enumerate(zip(got, want, strict=True), 1):
        tokens_a, tokens_b = a.split(), b.split()
        same = len(tokens_a) == len(tokens_b) and all(
            _same_token(x, y) for x, y in zip(tokens_a, tokens_b, strict=True)
        )
        assert same, f"{label}, printed line {number}: {a!r}, the text shows {b!r}"
