"""`taichi-shear` command line: one subcommand per stage of the data flow.

Every bad argument ends in one line on stderr naming what was wrong and what is allowed,
and exit status 2, before any work is done. Heavy imports (taichi, matplotlib) happen inside
the subcommand that needs them, so `taichi-shear narrow` never compiles a kernel.

Exit status: 0 done; 1 a failure at run time (one line; `--debug` shows the traceback);
2 refused before any work (bad input, a run directory holding another run); 3 the results are
written but a figure failed to draw; 130 interrupted (what is done is kept: run again to resume).
"""
from __future__ import annotations

import os
import sys

from ..texts import first_line
from .errors import (EXIT_FAILED, EXIT_INTERRUPTED, EXIT_REFUSED, EXIT_RENDER_FAILED, Failed,
                     UsageError)
from .parser import build_parser

__all__ = ["main", "UsageError", "EXIT_FAILED", "EXIT_REFUSED", "EXIT_RENDER_FAILED",
           "EXIT_INTERRUPTED"]


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    # --debug anywhere on the line (before or after the subcommand)
    debug = "--debug" in argv or os.environ.get("TAICHI_SHEAR_DEBUG", "") not in ("", "0")
    argv = [a for a in argv if a != "--debug"]

    def say(message):
        if debug:
            import traceback

            traceback.print_exc()
        print(message, file=sys.stderr)

    try:
        args = build_parser().parse_args(argv)
        if getattr(args, "checkpoint_seconds", None) is None and hasattr(args, "checkpoint_seconds"):
            from ..runs.checkpoint import CHECKPOINT_SECONDS

            args.checkpoint_seconds = CHECKPOINT_SECONDS
        return args.func(args)
    except UsageError as err:
        say(first_line(err))
        return EXIT_REFUSED
    except Failed as err:
        say(f"taichi-shear: {first_line(err)}")
        return err.code
    except KeyboardInterrupt as err:
        # A run keeps what it finished and a checkpoint of the running case (RunInterrupted
        # says where); any other command has nothing to keep.
        say(f"taichi-shear: {getattr(err, 'message', 'interrupted')}")
        return EXIT_INTERRUPTED
    except MemoryError:
        say("taichi-shear: out of memory (lower lattice.R_over_d or sampling.replicas; "
            "`taichi-shear validate` estimates each case's memory)")
        return EXIT_FAILED
    except OSError as err:
        where = f"{err.filename}: " if getattr(err, "filename", None) else ""
        say(f"taichi-shear: {where}{err.strerror or first_line(err)}")
        return EXIT_FAILED
    except Exception as err:   # noqa: BLE001 - one line, never a traceback, unless --debug
        say(f"taichi-shear: failed: {type(err).__name__}: {first_line(err)} "
            "(--debug shows the traceback)")
        return EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
