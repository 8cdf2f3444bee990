"""What a command ends with: exit status, and the two errors that carry a one-line message."""
from __future__ import annotations

__all__ = ["UsageError", "Failed", "EXIT_FAILED", "EXIT_REFUSED", "EXIT_RENDER_FAILED",
           "EXIT_INTERRUPTED"]

#: 1 a failure at run time; 2 refused before any work; 3 results written but a figure failed
#: to draw or a law to fit; 130 interrupted (what is done is kept: run again to resume).
EXIT_FAILED, EXIT_REFUSED, EXIT_RENDER_FAILED, EXIT_INTERRUPTED = 1, 2, 3, 130


class UsageError(Exception):
    """Bad input from the user: printed as one line, exit status 2."""


class Failed(Exception):
    """A failure after the checks (one line, exit status `code`)."""

    def __init__(self, message, code=EXIT_FAILED):
        super().__init__(message)
        self.code = code
