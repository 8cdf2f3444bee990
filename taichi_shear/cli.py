"""`taichi-shear` command line: one subcommand per stage of the data flow.

Every bad argument ends in one line on stderr naming what was wrong and what is allowed,
and exit status 2, before any work is done. Heavy imports (taichi, matplotlib) happen inside
the subcommand that needs them, so `taichi-shear narrow` never compiles a kernel.
"""
from __future__ import annotations

import argparse
import json
import math
import sys

__all__ = ["main", "UsageError"]


class UsageError(Exception):
    """Bad input from the user: printed as one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, not argparse's usage block
        raise UsageError(f"{self.prog}: {message}")


def _nonneg_float_or_inf(name):
    def parse(text):
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{name} must be a number >= 0 or 'inf' (got {text!r})") from None
        if math.isnan(value) or value < 0:
            raise argparse.ArgumentTypeError(f"{name} must be a number >= 0 or 'inf' (got {text!r})")
        return value
    return parse


def _positive_float(name):
    def parse(text):
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number > 0 (got {text!r})") from None
        if not (value > 0) or math.isinf(value):
            raise argparse.ArgumentTypeError(f"{name} must be a finite number > 0 (got {text!r})")
        return value
    return parse


def _cmd_narrow(args):
    from .narrow import narrow_band

    band = narrow_band(args.H_over_R, args.lam)
    if args.json:
        print(json.dumps(band.to_json()))
    else:
        print(band.describe())
    return 0



def _cmd_bench(args):
    from .bench import bench_engine

    out = bench_engine(seconds=args.seconds, replicas=args.replicas, threads=args.threads)
    if args.json:
        print(json.dumps(out))
    else:
        print(f"Taichi engine: {out['bands_per_s']:.0f} bands/s ({out['replicas']} replicas, "
              f"{out['threads']} threads; {out['bands_per_s_with_maps']:.0f} with maps)")
        print(f"scipy dijkstra: {out['scipy_bands_per_s']:.0f} bands/s")
        print(f"ratio: {out['ratio']:.1f}x  (with maps: {out['ratio_with_maps']:.1f}x)")
    return 0


def _positive_int(name):
    def parse(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer >= 1 (got {text!r})") from None
        if value < 1:
            raise argparse.ArgumentTypeError(f"{name} must be an integer >= 1 (got {text!r})")
        return value
    return parse


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="taichi-shear", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("narrow", help="fluctuation-free band of the continuum model (no kernels)")
    p.add_argument("--H-over-R", dest="H_over_R", type=_positive_float("--H-over-R"), required=True)
    p.add_argument("--lam", type=_nonneg_float_or_inf("--lam"), required=True,
                   help="g~/P~ in [0, inf]; 'inf' is a free surface, 0 a weightless layer under a lid")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_narrow)

    p = sub.add_parser("bench", help="speed against the scipy baseline, measured in one run")
    p.add_argument("target", choices=["engine"], help="what to benchmark")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--seconds", type=_positive_float("--seconds"), default=5.0,
                   help="time per measurement (default 5)")
    p.add_argument("--replicas", type=_positive_int("--replicas"), default=None)
    p.add_argument("--threads", type=_positive_int("--threads"), default=None)
    p.set_defaults(func=_cmd_bench)
    return parser


def main(argv=None) -> int:
    try:
        args = build_parser().parse_args(argv)
        return args.func(args)
    except UsageError as err:
        print(str(err).splitlines()[0], file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
