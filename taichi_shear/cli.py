"""`taichi-shear` command line: one subcommand per stage of the data flow.

Every bad argument ends in one line on stderr naming what was wrong and what is allowed,
and exit status 2, before any work is done. Heavy imports (taichi, matplotlib) happen inside
the subcommand that needs them, so `taichi-shear narrow` never compiles a kernel.

Exit status: 0 done; 1 a failure at run time (one line; `--debug` shows the traceback);
2 refused before any work (bad input, a run directory holding another run); 3 the results are
written but a figure failed to draw; 130 interrupted (what is done is kept: run again to resume).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

from .reports import describe_fits, describe_transitions
from .texts import first_line

__all__ = ["main", "UsageError", "EXIT_FAILED", "EXIT_REFUSED", "EXIT_RENDER_FAILED",
           "EXIT_INTERRUPTED"]

EXIT_FAILED, EXIT_REFUSED, EXIT_RENDER_FAILED, EXIT_INTERRUPTED = 1, 2, 3, 130


class UsageError(Exception):
    """Bad input from the user: printed as one line, exit status 2."""


class _Failed(Exception):
    """A failure after the checks (one line, exit status `code`)."""

    def __init__(self, message, code=EXIT_FAILED):
        super().__init__(message)
        self.code = code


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


def _cmd_narrow(args):
    from .narrow import narrow_band

    band = narrow_band(args.H_over_R, args.lam)
    if args.json:
        print(json.dumps(band.to_json()))
    else:
        print(band.describe())
    return 0


def _load(args):
    """The scenario, validated: the schema, then the figures, arch and memory (preflight)."""
    from .scenario import ScenarioError, load_scenario

    try:
        sc = load_scenario(args.scenario, args.set or ())
        for note in sc.notes:
            print(f"taichi-shear: {note}", file=sys.stderr)
        from .preflight import check_scenario

        return sc, check_scenario(sc)
    except ScenarioError as err:
        raise UsageError(str(err)) from None


def _size(n):
    from .preflight import _size as size

    return size(n)


def _cmd_validate(args):
    sc, found = _load(args)
    cases = sc.cases()
    renders = ", ".join(sc.renders) or "none (numbers only)"
    text = (f"{args.scenario}: ok: scenario {sc.name!r}, model {sc.model}, "
            f"{len(cases)} cases, renders {renders}")
    if sc.transitions is not None:
        text += f", transitions refined at {len(sc.transition_lams())} lam"
    big = found["largest_case"]
    if big is not None:
        text += f", largest case {big['case']} needs ~{_size(2 * big['bytes'])}"
        if found["available_bytes"] is not None:
            text += f" of {_size(found['available_bytes'])} available"
    print(text)
    return 0


def _cmd_run(args):
    from .rundir import RunDirError
    from .run import run_scenario
    from .scenario import ScenarioError

    sc, _ = _load(args)        # the preflight, once: before any cluster starts
    out = Path(args.out) if args.out else Path("renders") / sc.name
    t0 = time.perf_counter()
    from .cluster import ClusterError, client_for

    if args.threads_per_worker is not None and args.workers is None and args.scheduler is None:
        raise UsageError("run: --threads-per-worker needs --workers or --scheduler")
    try:
        # --workers / --scheduler: the cases on a Dask cluster, this process writes `out`
        with client_for(sc, args.workers, args.scheduler, args.threads_per_worker) as (
                client, worker_threads):
            report = run_scenario(sc, out, show_progress=not args.quiet,
                                  overwrite=args.overwrite,
                                  checkpoint_seconds=args.checkpoint_seconds,
                                  client=client,
                                  worker_threads=worker_threads)
    except (ScenarioError, RunDirError) as err:
        raise UsageError(str(err)) from None
    except ClusterError as err:
        raise _Failed(str(err)) from None
    summary = report.summary
    if report.status == "complete":
        print(f"{out}: already holds the complete results of scenario {sc.name!r} "
              f"({len(summary['cases'])} cases); nothing to run (redraw: taichi-shear render "
              f"{out}; recompute: --overwrite)")
        if report.figure_errors:
            failed = "; ".join(f"{k}: {v}" for k, v in report.figure_errors.items())
            raise _Failed(f"{len(report.figure_errors)} figure(s) of {out} could not be drawn "
                          f"again ({failed})", EXIT_RENDER_FAILED)
        return 0
    drew = "" if not sc.renders else f" and {out}/renders/"
    print(f"wrote {out}/summary.json ({len(summary['cases'])} cases){drew} "
          f"in {time.perf_counter() - t0:.1f} s"
          + (f" ({len(report.kept)} cases kept from the interrupted run)" if report.kept else ""))
    for entry in summary["cases"][:20]:
        r = entry["R_H_over_R"]
        rh = "closed" if r is None else f"R_H/R = {r['value']:.3f}" + (
            f" ± {r['stderr']:.3f}" if r["stderr"] is not None else " (no error estimate)")
        print(f"  H/R={entry['H_over_R']:g} lam={entry['lam']}: {rh}, "
              f"open {entry['fraction_open']:.3g}")
    if report.figure_errors:
        failed = "; ".join(f"{k}: {v}" for k, v in report.figure_errors.items())
        raise _Failed(f"the results are written to {out}, but {len(report.figure_errors)} "
                      f"figure(s) failed to draw ({failed}); redraw with taichi-shear render "
                      f"{out}", EXIT_RENDER_FAILED)
    return 0


def _run_dir_arg(command, path):
    run_dir = Path(path)
    if not (run_dir / "summary.json").is_file():
        raise UsageError(f"{command}: {run_dir}: not a run directory (no summary.json)")
    return run_dir


def _cmd_render(args):
    from .identity import read_yaml
    from .renders import draw_figures
    from .rundir import write_into_run
    from .scenario import figures_for

    run_dir = _run_dir_arg("render", args.dir)
    figures = args.figures
    if not figures:
        settings = read_yaml(run_dir / "scenario.yaml")
        if settings is None or "renders" not in settings:
            raise UsageError(f"render: {run_dir / 'scenario.yaml'}: not readable; name the "
                             "figures with --figures")
        figures = figures_for(settings)
    try:
        paths, errors = write_into_run(run_dir, lambda tmp: draw_figures(
            run_dir, out_dir=tmp / "renders", figures=figures))
    except ValueError as err:
        raise UsageError(f"render: {first_line(err)}") from None
    print(f"wrote {len(paths)} images to {run_dir / 'renders'}")
    if errors:
        failed = "; ".join(f"{k}: {v}" for k, v in errors.items())
        raise _Failed(f"{len(errors)} figure(s) of {run_dir} could not be drawn ({failed})",
                      EXIT_RENDER_FAILED)
    return 0


def _cmd_fit(args):
    from .laws import FitError, fit_dir
    from .rundir import write_into_run

    run_dir = _run_dir_arg("fit", args.dir)

    def fit_and_draw(tmp):
        fits = fit_dir(run_dir, out_dir=tmp)
        from .renders.laws import render_fits

        render_fits(run_dir, fits, out_dir=tmp / "renders")
        return fits

    try:
        fits = write_into_run(run_dir, fit_and_draw)
    except FitError as err:
        raise UsageError(f"fit: {first_line(err)}") from None
    print(json.dumps(fits, indent=2) if args.json else describe_fits(fits))
    failed = [law for law in ("position", "width", "axial")
              if "error" in (fits.get(law) or {"error": "absent"})]
    if failed:
        raise _Failed(f"{run_dir / 'fits.json'} is written, but {len(failed)} of 3 laws could "
                      f"not be fitted ({', '.join(failed)}: see above)", EXIT_RENDER_FAILED)
    return 0


#: The scenario `taichi-shear threshold` uses without a scenario file: the paper's grain size
#: and the package's defaults for everything else (--set changes any of it).
_THRESHOLD_DEFAULT = """name: threshold
lattice: {R_over_d: 100}
grid: {H_over_R: [0.5], lam: [inf]}
transitions: {}
renders: []
"""


def _cmd_threshold(args):
    from .scenario import ScenarioError, load_scenario

    sets = list(args.set or ())
    if args.lam:
        sets.append("transitions.lam=[" + ", ".join(
            "inf" if math.isinf(v) else repr(v) for v in args.lam) + "]")
    try:
        if args.scenario:
            sc = load_scenario(args.scenario, sets)
        else:
            sc = load_scenario("threshold (built in)", sets, text=_THRESHOLD_DEFAULT)
        if sc.transitions is None:
            raise UsageError(f"threshold: {args.scenario}: has no 'transitions' section; "
                             "give --lam or --set transitions.lam=[...]")
        settings = sc.finder_settings()
    except ScenarioError as err:
        raise UsageError(str(err)) from None
    except ValueError as err:          # FinderSettings' own check
        raise UsageError(f"threshold: {first_line(err)}") from None
    for note in sc.notes:
        print(f"taichi-shear: {note}", file=sys.stderr)
    default = "threshold" if not args.scenario else f"{sc.name}-threshold"
    out = Path(args.out) if args.out else Path("renders") / default
    from .rundir import RunDirError
    from .threshold import threshold_into

    try:
        result = threshold_into(sc, settings, out, overwrite=args.overwrite,
                                show_progress=not args.quiet)
    except RunDirError as err:
        raise UsageError(f"threshold: {err}") from None
    print(json.dumps(result, indent=2) if args.json else describe_transitions(result, out))
    return 0


def _cmd_bench(args):
    if args.breakdown:
        from .bench import bench_breakdown, format_breakdown

        outs = [bench_breakdown(R_over_d=R, replicas=args.replicas, threads=args.threads,
                                bands=150 if R <= 100 else 30, warm_up=20 if R <= 100 else 10)
                for R in (100, 400)]
        print(json.dumps(outs) if args.json else "\n".join(map(format_breakdown, outs)))
        return 0
    from .bench import bench_engine

    out = bench_engine(seconds=args.seconds, replicas=args.replicas, threads=args.threads)
    if args.json:
        print(json.dumps(out))
    else:
        lat, st = out["lattice"], out["strengths"]
        print(f"Case defaults ({lat['stencil']} neighbours, {lat['move_cost']} move costs, "
              f"{st['distribution']} {st['width']}, xi = {st['xi']}):")
        print(f"  Taichi engine: {out['bands_per_s']:.0f} bands/s ({out['replicas']} replicas, "
              f"{out['threads']} threads; {out['bands_per_s_with_maps']:.0f} with maps)")
        print(f"  scipy dijkstra: {out['scipy_bands_per_s']:.0f} bands/s")
        print(f"  ratio: {out['ratio']:.1f}x  (with maps: {out['ratio_with_maps']:.1f}x)")
        for row in out.get("scaling", {}).get("sizes", []):
            print(f"  R/d {row['R_over_d']}: {row['bands_per_s']:.0f} vs "
                  f"{row['scipy_bands_per_s']:.0f} bands/s, ratio {row['ratio']:.1f}x")
        if "scaling" in out:
            print(f"  time per band ~ N^{out['scaling']['exponent_100_400']:.2f} from R/d 100 "
                  f"to 400 (scipy N^{out['scaling']['scipy_exponent_100_400']:.2f})")
        for o in out["others"]:
            print(f"{o['name']}: {o['bands_per_s']:.0f} vs {o['scipy_bands_per_s']:.0f} bands/s, "
                  f"ratio {o['ratio']:.1f}x")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="taichi-shear", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    parser.add_argument("--debug", action="store_true",
                        help="show the traceback of a failure (also: TAICHI_SHEAR_DEBUG=1)")
    p = sub.add_parser("narrow", help="fluctuation-free band of the continuum model (no kernels)")
    p.add_argument("--H-over-R", dest="H_over_R", type=_layer_height("--H-over-R"), required=True)
    p.add_argument("--lam", type=_nonneg_float_or_inf("--lam"), required=True,
                   help="g~/P~ in [0, inf]; 'inf' is a free surface, 0 a weightless layer under a lid")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_narrow)

    for name, helptext in (("run", "run a scenario: results, summary.json and renders"),
                           ("validate", "check a scenario completely without running it")):
        p = sub.add_parser(name, help=helptext)
        p.add_argument("scenario", help="scenario YAML file")
        p.add_argument("--set", action="append", metavar="KEY.PATH=VALUE",
                       help="override a scenario key, e.g. --set sampling.bands=200 or --set preset=fast")
        if name == "run":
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
        p.set_defaults(func=_cmd_run if name == "run" else _cmd_validate)

    p = sub.add_parser("render", help="redraw the images of a run from its saved results")
    p.add_argument("dir", help="run directory")
    p.add_argument("--figures", nargs="+", help="subset of figures to draw")
    p.set_defaults(func=_cmd_render)

    p = sub.add_parser("fit", help="fit the paper's scaling laws to a run's summary.json")
    p.add_argument("dir", help="run directory")
    p.add_argument("--json", action="store_true", help="print fits.json")
    p.set_defaults(func=_cmd_fit)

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
    p.set_defaults(func=_cmd_threshold)

    p = sub.add_parser("bench", help="speed against the scipy baseline, measured in one run")
    p.add_argument("target", choices=["engine"], help="what to benchmark")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--seconds", type=_positive_float("--seconds"), default=5.0,
                   help="time per measurement (default 5)")
    p.add_argument("--replicas", type=_positive_int("--replicas"), default=None)
    p.add_argument("--threads", type=_positive_int("--threads"), default=None)
    p.add_argument("--breakdown", action="store_true",
                   help="time each step of a band (relax, invalidate, trace, record, refresh, "
                        "reseed) at R/d 100 and 400 instead")
    p.set_defaults(func=_cmd_bench)
    return parser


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
            from .checkpoint import CHECKPOINT_SECONDS

            args.checkpoint_seconds = CHECKPOINT_SECONDS
        return args.func(args)
    except UsageError as err:
        say(first_line(err))
        return EXIT_REFUSED
    except _Failed as err:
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
