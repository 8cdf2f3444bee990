"""Figures of a run, redrawn from its files on disk (never from a live simulation).

    from taichi_shear.renders import render_run
    render_run("runs/fig2")                    # figures named in scenario.yaml `renders`
    render_run("runs/fig2", figures=["fig2"])  # or by name, see FIGURES

Reads `summary.json` and `cases/NNN.npz` (see `results`), writes PNGs (and one GIF for
"animation") into `renders/`. Off-screen only: the Agg backend, no window is ever opened.
Nothing here imports taichi, so a run can be redrawn on any machine with numpy and matplotlib.

Figures (the paper's numbering):
    cases      one PNG per case: the mirrored occurrence map P(r, h) and the profile R_h(h)
               with the continuum narrow band.
    fig2       occurrence maps, rows H/R = 0.48 ... 1.10 (bottom to top), columns g~ = 0.01,
               1, 100, all at P~ = 1; one shared colour scale.
    fig3       phase maps over (g~, H/R) of R_H/R, W_H/R and 1 - Omega_H(0)/Omega with the
               open/closed transition (fraction of open bands = 1/2).
    fig4       R_H/R vs g~ and vs lam, W_H/R and Omega_H(0)/Omega vs H/R.
    fig5b      R_h(h) in the bulk for H/R = 0.55 at lam = 0.25, 0.5, inf.
    animation  GIF: each instantaneous band over the occurrence map accumulated so far.
    laws       the fitted laws, Fig. 4c-f (laws.py here), fitted from summary.json.
    linear_law the linear cell's W_H/d against H/d per lam with the fitted A (H/d)^beta
               (study/linear_width.py), from summary.json; >= 3 heights per lam.

Modules: common (reading, shared drawing), maps (cases, fig2, fig5b, animation: from the
saved arrays), phase (fig3, fig4: from summary.json), laws (Fig. 4c-f: from the fits), linear
(the linear cell's case panel and linear_law), jobs (the figures drawn side by side in worker
processes, one per core: the same files as drawn one after the other, `workers=1`).
"""
from __future__ import annotations

from pathlib import Path

from ..results import FIGURES, read_summary
from ..texts import first_line
from .common import load_cases
from . import jobs
from .jobs import DrawingPool, collect, plan, run_jobs
from .animation import draw_animation, select_animation
from .maps import draw_cases, draw_fig2, draw_fig5b, select_cases, select_fig2, select_fig5b
from .phase import draw_fig3, draw_fig4, select_fig3, select_fig4
from .linear import draw_law, select_law

__all__ = ["FIGURES", "render_run", "draw_figures", "check_figures"]


def _fig_laws(summary, out_dir: Path) -> list:
    # fitted here from the summary (a run also writes them to fits.json: the same numbers)
    from .laws import draw_fits
    from ..study.laws import fit_laws

    return draw_fits(summary, fit_laws(summary), out_dir)


# name -> (select: picks the cases or raises ValueError saying what is missing, draw)
_FIGS = {"cases": (select_cases, draw_cases), "fig2": (select_fig2, draw_fig2),
         "fig3": (select_fig3, draw_fig3), "fig4": (select_fig4, draw_fig4),
         "fig5b": (select_fig5b, draw_fig5b), "animation": (select_animation, draw_animation),
         "laws": (lambda cases, summary: summary, _fig_laws),
         "linear_law": (lambda cases, summary: select_law(summary), draw_law)}


def _draws() -> dict:
    return {name: draw for name, (_, draw) in _FIGS.items()}


def _figures_from_scenario(run_dir: Path):
    path = run_dir / "scenario.yaml"
    if not path.exists():
        return ["cases"]
    import yaml

    doc = yaml.safe_load(path.read_text()) or {}
    names = doc.get("renders") if isinstance(doc, dict) else None
    if names is None:
        return ["cases"]
    if isinstance(names, str):
        names = [names]
    return list(names)


def _figure_names(run_dir: Path, figures) -> list:
    names = _figures_from_scenario(run_dir) if figures is None else list(figures)
    return list(dict.fromkeys(names))       # a figure named twice is drawn once


def _check_names(names, allowed, what="figure"):
    bad = [n for n in names if n not in allowed]
    if bad:
        raise ValueError(f"unknown {what} name(s) {', '.join(map(repr, bad))}; "
                         f"allowed: {', '.join(allowed)}")


def check_figures(names, cases, summary):
    """Run each figure's case selection only, drawing nothing (what validation checks).

    Args:
        names: figure names.
        cases: [(stem, arrays)] as `load_cases` gives them; the selections read only each
            case's "meta" and which arrays it has, so stand-ins with those keys suffice.
        summary: the summary dict (the selections read the controls of its cases).
    Raises:
        ValueError: an unknown name, or the first figure whose cases are missing (which ones).
    """
    _check_names(names, FIGURES)
    for name in names:
        _FIGS[name][0](cases, summary)


def render_run(run_dir, out_dir=None, figures=None, workers=None) -> list:
    """Draw a run's figures from its files.

    Args:
        run_dir: directory with summary.json and cases/NNN.npz.
        out_dir: where the files go (default run_dir/renders; created if needed).
        figures: names from FIGURES (each drawn once); None reads the list under `renders`
            in run_dir/scenario.yaml, or draws ["cases"] when there is none.
        workers: processes to draw in (jobs.py; default: the cores this process may use,
            1: all here, in order). The files are the same either way.
    Returns:
        list of pathlib.Path of the files written, in the order of `figures`.
    Raises:
        ValueError: an unknown figure name, or a figure whose cases are not in the run (the
            message says which cases it needs).
        FileNotFoundError: no summary.json in run_dir.
    """
    run_dir = Path(run_dir)
    names = _figure_names(run_dir, figures)
    _check_names(names, FIGURES)
    summary = _read_summary(run_dir)
    cases = load_cases(run_dir)
    out_dir = run_dir / "renders" if out_dir is None else Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    # Every figure picks its cases first, so a missing case stops the call before any file
    # is written.
    selected = [(name, _FIGS[name][0](cases, summary)) for name in names]
    drawn = _draw_all(selected, out_dir, workers)
    paths = []
    for name in names:
        got, err = drawn[name]
        if err is not None:
            raise err
        paths += got
    return paths


def _draw_all(selected, out_dir: Path, workers, pool=None) -> dict:
    """{figure: (paths, None) or ([], exception)} of the selected figures (jobs.py)."""
    workers = pool.workers if pool is not None else (
        jobs.default_workers() if workers is None else max(1, int(workers)))
    planned = plan(selected, _draws(), parts=workers)
    return collect(planned, run_jobs(planned, out_dir, workers, pool), out_dir)


def start_pool(figures, cases_meta, workers=None):
    """A DrawingPool (jobs.py) for a run that will draw `figures`, or None where there is
    nothing to draw early or no second process to draw in.

    Args:
        cases_meta: the cases' controls (Case.to_json() of each: what their saved meta
            holds), for the narrow bands that the case panels and fig5b draw.
    """
    workers = jobs.default_workers() if workers is None else max(1, int(workers))
    if workers <= 1 or not figures:
        return None
    from .common import narrow_key

    keys = [narrow_key(m) for m in cases_meta] if {"cases", "fig5b"} & set(figures) else []
    return DrawingPool(workers, keys)


def submit_case(pool, figures, stem: str, arrays: dict, banded: set, out_dir: Path):
    """Give `pool` the figures of one case that can be drawn now that the case is kept: its
    panel, and the animation if this is the case it shows (the first, by file name, saved
    with its bands).

    Args:
        banded: the stems of the cases kept so far that hold bands (this one is added).
    """
    selected = []
    if "cases" in figures:
        selected.append(("cases", select_cases([(stem, arrays)], None)))
    if "bands_sample" in arrays:
        if "animation" in figures and not any(s < stem for s in banded):
            selected.append(("animation", select_animation([(stem, arrays)], None)))
        banded.add(stem)
    if selected and pool.has_room():
        out_dir.mkdir(parents=True, exist_ok=True)
        for job in plan(selected, _draws(), parts=pool.workers):
            pool.submit(job, out_dir)


def _read_summary(run_dir: Path) -> dict:
    path = run_dir / "summary.json"
    try:
        summary = read_summary(run_dir)
        if not isinstance(summary, dict) or not isinstance(summary.get("cases"), list):
            raise ValueError
    except FileNotFoundError:
        raise
    except (ValueError, UnicodeDecodeError):
        raise ValueError(f"{path}: not a readable summary.json") from None
    return summary


def draw_figures(run_dir, out_dir=None, figures=None, workers=None,
                 pool=None) -> tuple[list, dict]:
    """Draw each figure that can be drawn; one that cannot does not stop the others.

    Args: as render_run's, and
        pool: a DrawingPool to draw in (start_pool), which may hold some of the figures
            already (submit_case).

    Returns:
        (paths written, {figure: one-line reason} of those not drawn). A damaged case file
        is named in the reason of every figure that needs it.
    Raises:
        ValueError: an unknown figure name, or no readable summary.json (named).
    """
    run_dir = Path(run_dir)
    names = _figure_names(run_dir, figures)
    _check_names(names, FIGURES)
    summary = _read_summary(run_dir)
    unreadable = {}
    cases = load_cases(run_dir, unreadable)
    if summary.get("model") != "narrow":
        have = {stem for stem, _ in cases} | {Path(p).stem for p in unreadable}
        for k in range(len(summary["cases"])):
            if f"{k:03d}" not in have:
                unreadable[str(run_dir / "cases" / f"{k:03d}.npz")] = "missing"
    damaged = "; ".join(f"{p}: {why}" for p, why in unreadable.items())
    out_dir = run_dir / "renders" if out_dir is None else Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    failed, selected = {}, []
    for name in names:
        try:
            selected.append((name, _FIGS[name][0](cases, summary)))
        except Exception as err:        # noqa: BLE001 - one line per figure, the rest go on
            failed[name] = err
    drawn = _draw_all(selected, out_dir, workers, pool)
    paths, errors = [], {}
    for name in names:
        got, err = drawn.get(name, ([], failed.get(name)))
        if err is not None:             # a figure is drawn whole or named: none of its files
            text = f"{type(err).__name__}: {first_line(err)}"
            errors[name] = text + (f" ({damaged})" if damaged else "")
        else:
            paths += got
    if damaged and "cases" in names and "cases" not in errors:
        # the per-case figure draws the readable cases; the others are named, not skipped
        errors["cases"] = f"not drawn for {damaged}"
    return paths, errors
