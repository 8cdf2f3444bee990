"""The command line's grammar: subcommands, their arguments, and argument types that refuse a
bad value in one line naming what is allowed."""
from __future__ import annotations

import argparse
import math

from . import commands
from .errors import UsageError
from .predict_cmd import add_predict_parser

__all__ = ["build_parser"]


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, not argparse's usage block
        raise UsageError(f"{self.prog}: {message}")


def _number(name, convert, ok, allowed):
    """argparse type: convert the text, check it, or refuse in one line naming what is allowed."""
    def parse(text):
        try:
            value = convert(text)
        except ValueError:
            value = None
        if value is None or not ok(value):
            raise argparse.ArgumentTypeError(f"{name} must be {allowed} (got {text!r})")
        return value
    return parse


def _nonneg_float_or_inf(name):
    return _number(name, float, lambda v: v >= 0, "a number >= 0 or 'inf'")   # NaN fails v >= 0


def _positive_float(name):
    return _number(name, float, lambda v: 0 < v < math.inf, "a finite number > 0")


def _positive_int(name):
    return _number(name, int, lambda v: v >= 1, "an integer >= 1")


def _layer_height(name):
    # The layer heights every solver accepts (the scenario schema's H_over_R).
    return _number(name, float, lambda v: 0 < v <= 10, "a number in (0, 10]")


def _nonneg_float(name):
    return _number(name, float, lambda v: 0 <= v < math.inf, "a finite number >= 0")


def _version() -> str:
    """The installed distribution's version (the one pip reports)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("taichi_shear")
    except PackageNotFoundError:   # run from a source tree that was never installed
        from .. import __version__

        return __version__


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="taichi-shear",
                     description="one subcommand per stage of the data flow")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    parser.add_argument("--debug", action="store_true",
                        help="show the traceback of a failure (also: TAICHI_SHEAR_DEBUG=1)")
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}",
                        help="print the installed version and exit")
    for add in (_add_narrow, _add_run_and_validate, _add_render_and_fit, _add_threshold,
                _add_bench, add_predict_parser):
        add(sub)
    return parser


def _add_narrow(sub):
    p = sub.add_parser("narrow", help="fluctuation-free band of the continuum model (no kernels)")
    p.add_argument("--H-over-R", dest="H_over_R", type=_layer_height("--H-over-R"), required=True,
                   help="layer height H/R, in (0, 10]")
    p.add_argument("--lam", type=_nonneg_float_or_inf("--lam"), required=True,
                   help="g~/P~ in [0, inf]; 'inf' is a free surface, 0 a weightless layer under a lid")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=commands.cmd_narrow)


def _add_run_and_validate(sub):
    for name, helptext in (("run", "run a scenario: results, summary.json and renders"),
                           ("validate", "check a scenario completely without running it")):
        p = sub.add_parser(name, help=helptext)
        p.add_argument("scenario", help="scenario YAML file")
        p.add_argument("--set", action="append", metavar="KEY.PATH=VALUE",
                       help="override a scenario key, e.g. --set sampling.bands=200 or --set preset=fast")
        p.add_argument("--max-cases", type=_positive_int("--max-cases"), default=None,
                       metavar="N", help="refuse a scenario of more than N cases (default "
                       "10000: a grid with a typo is seen before it starts)")
        if name == "run":
            _add_run_options(p)
        p.set_defaults(func=commands.cmd_run if name == "run" else commands.cmd_validate)


def _add_run_options(p):
    p.add_argument("--out", help="run directory (default renders/<name>/)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the results of another scenario in the run directory "
                        "(kept until this run has completed) or recompute this one's")
    p.add_argument("--checkpoint-seconds", type=_nonneg_float("--checkpoint-seconds"),
                   default=None, metavar="S",
                   help="seconds of compute between checkpoints of the running case "
                        "(default 30; 0: after every chunk)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=_positive_int("--workers"), default=None,
                       metavar="N", help="run the cases on a Dask LocalCluster of N "
                       "worker processes on this machine")
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="run the cases on the running Dask cluster at ADDRESS "
                       "(e.g. tcp://10.0.0.5:8786); this process writes the results")
    p.add_argument("--threads-per-worker", type=_positive_int("--threads-per-worker"),
                   default=None, metavar="T",
                   help="Taichi threads of each worker process (default: the cores "
                        "divided among --workers; all of a worker's machine with "
                        "--scheduler)")


def _add_render_and_fit(sub):
    p = sub.add_parser("render", help="redraw the images of a run from its saved results")
    p.add_argument("dir", help="run directory")
    p.add_argument("--figures", nargs="+", help="subset of figures to draw")
    p.set_defaults(func=commands.cmd_render)

    p = sub.add_parser("fit", help="fit the paper's scaling laws to a run's summary.json")
    p.add_argument("dir", help="run directory")
    p.add_argument("--json", action="store_true", help="print fits.json")
    p.set_defaults(func=commands.cmd_fit)


def _add_threshold(sub):
    p = sub.add_parser("threshold", help="the open -> closed transition of each lam, "
                       "resolved to one lattice row, with its tail sampled")
    p.add_argument("scenario", nargs="?", default=None,
                   help="scenario YAML file (default: the package's defaults at R/d = 100)")
    p.add_argument("--lam", type=_nonneg_float_or_inf("--lam"), action="append",
                   help="a lam to locate (repeat for several); default: the scenario's")
    p.add_argument("--set", action="append", metavar="KEY.PATH=VALUE",
                   help="override a scenario key, e.g. --set lattice.R_over_d=60 or "
                        "--set transitions.floor=1e-4")
    p.add_argument("--out", help="folder for transitions.json and the row cases "
                   "(default renders/<name>-threshold/, without a scenario renders/threshold/)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace a transitions.json of other settings in --out")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print transitions.json")
    p.set_defaults(func=commands.cmd_threshold)


def _add_bench(sub):
    p = sub.add_parser("bench", help="speed against the scipy baseline, measured in one run")
    p.add_argument("target", choices=["engine"], help="what to benchmark")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--seconds", type=_positive_float("--seconds"), default=5.0,
                   help="time per measurement and side (default 5), in 3 slices: scipy and "
                        "the engine take turns")
    p.add_argument("--replicas", type=_positive_int("--replicas"), default=None)
    p.add_argument("--threads", type=_positive_int("--threads"), default=None)
    p.add_argument("--breakdown", action="store_true",
                   help="time each step of a band (search, trace, record, update, refresh, "
                        "repair) at R/d 100 and 400 instead")
    p.set_defaults(func=commands.cmd_bench)
