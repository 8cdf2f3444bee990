"""One-line texts for the user: every refusal, failure and remark is one line on stderr."""
from __future__ import annotations

import sys

__all__ = ["first_line", "notice"]


def first_line(err) -> str:
    """The first line of an exception's message (its type's name if it has none): errors from
    numpy, scipy or YAML can run to several lines, and the house style is one."""
    lines = str(err).strip().splitlines()
    return lines[0] if lines else type(err).__name__


def notice(message: str):
    """One line for the user on stderr (stdout is for results)."""
    print(f"taichi-shear: {message}", file=sys.stderr, flush=True)
