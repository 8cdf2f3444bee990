"""The subcommands, one function each: arguments in, one stage of the data flow run, text out.

Heavy imports (taichi, matplotlib) happen inside the subcommand that needs them, so
`taichi-shear narrow` never compiles a kernel.
"""
from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

from ..texts import first_line
from .errors import EXIT_RENDER_FAILED, Failed, UsageError
from .reports import describe_fits, describe_transitions

__all__ = ["cmd_narrow", "cmd_validate", "cmd_run", "cmd_render", "cmd_fit", "cmd_threshold",
           "cmd_bench"]


def cmd_narrow(args):
    from ..model.narrow.band import narrow_band

    band = narrow_band(args.H_over_R, args.lam)
    if args.json:
        print(json.dumps(band.to_json()))
    else:
        print(band.describe())
    return 0


def _load(args):
    """The scenario, validated: the schema, then the figures, arch and memory (preflight)."""
    from ..runs.scenario import ScenarioError, load_scenario

    try:
        sc = load_scenario(args.scenario, args.set or (), max_cases=args.max_cases)
        for note in sc.notes:
            print(f"taichi-shear: {note}", file=sys.stderr)
        from ..runs.preflight import check_scenario

        return sc, check_scenario(sc)
    except ScenarioError as err:
        raise UsageError(str(err)) from None


def _size(n):
    from ..machine import size_text as size

    return size(n)


def cmd_validate(args):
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
    from ..runs.cost import cost_text, scenario_cost

    print(text + "; " + cost_text(scenario_cost(sc)))
    return 0


def cmd_run(args):
    from ..runs.folders import RunDirError
    from ..runs.runner import RunWriteFailed, run_scenario
    from ..runs.scenario import ScenarioError

    sc, _ = _load(args)        # the preflight, once: before any cluster starts
    out = Path(args.out) if args.out else Path("renders") / sc.name
    t0 = time.perf_counter()
    from ..runs.clients import ClusterError, client_for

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
    except (ClusterError, RunWriteFailed) as err:
        raise Failed(str(err)) from None
    summary = report.summary
    if report.status == "complete":
        redrawn = report.redrawn
        done = (f"drew the figures again, {len(redrawn)} of them were missing, failed or "
                f"changed ({', '.join(redrawn[:4])}{', ...' if len(redrawn) > 4 else ''})"
                if redrawn else
                f"nothing to run (redraw: taichi-shear render {out}; recompute: --overwrite)")
        print(f"{out}: already holds the complete results of scenario {sc.name!r} "
              f"({len(summary['cases'])} cases); {done}")
        if report.figure_errors:
            failed = "; ".join(f"{k}: {v}" for k, v in report.figure_errors.items())
            raise Failed(f"{len(report.figure_errors)} figure(s) of {out} could not be drawn "
                          f"again ({failed})", EXIT_RENDER_FAILED)
        return 0
    drew = "" if not sc.renders else f" and {out}/renders/"
    print(f"wrote {out}/summary.json ({len(summary['cases'])} cases){drew} "
          f"in {time.perf_counter() - t0:.1f} s"
          + (f" ({len(report.kept)} cases kept from the interrupted run)" if report.kept else ""))
    for entry in summary["cases"][:20]:
        if entry.get("geometry") == "linear":
            print(_linear_line(entry))
            continue
        r = entry["R_H_over_R"]
        rh = "closed" if r is None else f"R_H/R = {r['value']:.3f}" + (
            f" ± {r['stderr']:.3f}" if r["stderr"] is not None else " (no error estimate)")
        print(f"  H/R={entry['H_over_R']:g} lam={entry['lam']}: {rh}, "
              f"open {entry['fraction_open']:.3g}")
    if report.figure_errors:
        failed = "; ".join(f"{k}: {v}" for k, v in report.figure_errors.items())
        raise Failed(f"the results are written to {out}, but {len(report.figure_errors)} "
                      f"figure(s) failed to draw ({failed}); redraw with taichi-shear render "
                      f"{out}", EXIT_RENDER_FAILED)
    return 0


def _linear_line(entry) -> str:
    """A linear case's line: its centre and width at the top in grains, and any band that ran
    into a side edge of the lattice (a valid run has none)."""
    def est(e, scale):
        if e is None:
            return "none (fewer than 1 % of the bands reach the top)"
        err = "" if e["stderr"] is None else f" ± {e['stderr'] * scale:.2f}"
        return f"{e['value'] * scale:.2f}{err}"

    Rd = entry["R_over_d"] or 1
    line = (f"  linear H/d={entry.get('H_over_d', entry['H_over_R'])} lam={entry['lam']}: "
            f"X_H/d = {est(entry['X_H_over_R'], Rd)}, W_H/d = {est(entry['W_H_over_R'], Rd)}")
    edge = entry.get("bands_at_side_edge")
    if edge:
        line += (f"; {edge} bands reached a side edge of the lattice: widen lattice.margin "
                 f"(now {entry['half_width_over_d']} grains each side)")
    return line


def _run_dir_arg(command, path):
    """A finished run's directory, refused (exit 2) when it names or links to a path outside
    itself (runs/confine.py)."""
    from ..runs.folders import RunDirError, check_confined

    run_dir = Path(path)
    try:
        check_confined(run_dir)
    except RunDirError as err:
        raise UsageError(f"{command}: {first_line(err)}") from None
    if not (run_dir / "summary.json").is_file():
        raise UsageError(f"{command}: {run_dir}: not a run directory (no summary.json)")
    return run_dir


def cmd_render(args):
    from ..runs.identity import read_yaml
    from ..renders import draw_figures
    from ..runs.folders import write_into_run
    from ..runs.scenario import figures_for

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
    from ..runs.manifest import read_manifest, read_missing, write_manifest

    missing = read_missing(run_dir)          # figures a run failed to draw: drawn now?
    if missing:
        write_manifest(run_dir, read_manifest(run_dir) or {},
                       missing=[m for m in missing if m not in figures or m in errors])
    print(f"wrote {len(paths)} images to {run_dir / 'renders'}")
    if errors:
        failed = "; ".join(f"{k}: {v}" for k, v in errors.items())
        raise Failed(f"{len(errors)} figure(s) of {run_dir} could not be drawn ({failed})",
                      EXIT_RENDER_FAILED)
    return 0


def cmd_fit(args):
    from ..study.laws import FitError, fit_dir
    from ..runs.folders import write_into_run

    run_dir = _run_dir_arg("fit", args.dir)

    def fit_and_draw(tmp):
        fits = fit_dir(run_dir, out_dir=tmp)
        from ..renders.laws import render_fits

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
        raise Failed(f"{run_dir / 'fits.json'} is written, but {len(failed)} of 3 laws could "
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


def cmd_threshold(args):
    from ..runs.scenario import ScenarioError, load_scenario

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
    from ..runs.folders import RunDirError
    from ..runs.threshold import threshold_into

    try:
        result = threshold_into(sc, settings, out, overwrite=args.overwrite,
                                show_progress=not args.quiet)
    except RunDirError as err:
        raise UsageError(f"threshold: {err}") from None
    print(json.dumps(result, indent=2) if args.json else describe_transitions(result, out))
    return 0


def cmd_bench(args):
    if args.breakdown:
        from ..study.bench import bench_breakdown, format_breakdown

        outs = [bench_breakdown(R_over_d=R, replicas=args.replicas, threads=args.threads,
                                bands=150 if R <= 100 else 30, warm_up=20 if R <= 100 else 10)
                for R in (100, 400)]
        print(json.dumps(outs) if args.json else "\n".join(map(format_breakdown, outs)))
        return 0
    from ..study.bench import bench_engine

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
        print(f"  ratio: {out['ratio']:.1f}x{_spread(out)}  (with maps: "
              f"{out['ratio_with_maps']:.1f}x)")
        for row in out.get("scaling", {}).get("sizes", []):
            print(f"  R/d {row['R_over_d']}: {row['bands_per_s']:.0f} vs "
                  f"{row['scipy_bands_per_s']:.0f} bands/s, ratio {row['ratio']:.1f}x"
                  f"{_spread(row)}")
        if "scaling" in out:
            print(f"  time per band ~ N^{out['scaling']['exponent_100_400']:.2f} from R/d 100 "
                  f"to 400 (scipy N^{out['scaling']['scipy_exponent_100_400']:.2f})")
        for o in out["others"]:
            print(f"{o['name']}: {o['bands_per_s']:.0f} vs {o['scipy_bands_per_s']:.0f} bands/s, "
                  f"ratio {o['ratio']:.1f}x{_spread(o)}")
    return 0


def _spread(row) -> str:
    """' (slices 31.2-34.0x)': the ratio's range over the slices in which scipy and the
    engine took turns (study/bench.py), its error bar."""
    r = row.get("slice_ratios") or []
    return f" (slices {min(r):.1f}-{max(r):.1f}x)" if len(r) > 1 else ""
