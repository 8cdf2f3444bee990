"""Convergence of the lattice narrow band to the continuum narrow band.

    python benchmarks/convergence.py [--quick] [--json OUT] [--move-cost grains|endpoints]

For every case, stencil (4, 8, 16, 32, 48) and resolution R/d (25 ... 400) it finds the single
fluctuation-free lattice band (distribution "constant", mu = 1: one BandEngine step, one
replica) and compares it with `taichi_shear.model.narrow.narrow_band`:

* where the band ends: R_H/R for an open band (end node (i, j_top): R_H/R = i / (R/d)), h_axis/R
  for a closed dome (end node (0, j): h_axis/R = j / (R/d));
* its dissipation: lattice cost / (R/d) against E = int r^2 p ds (R = 1). The lattice cost is
  the sum over moves of their costs (default "grains": the length inside each crossed grain
  times its c = (r/R)^2 p(h); "endpoints": L (c_u + c_v) / 2), lengths in lattice units d, so
  one lattice unit of length is 1/(R/d) in units of R: E_lattice = cost / (R/d).

The continuum reference is taken at the nominal H/R (what a user asks for). The lattice has
n_h - 1 = round(H R/d) rows, i.e. its own H_lat = round(H R/d)/(R/d); where H_lat != H (e.g.
H/R = 0.3 at R/d = 25: H_lat = 0.32) the error also contains the rounding of the layer itself;
the JSON carries the error against the continuum at H_lat as well ("*_own_H").

Prints Markdown tables (the ones in benchmarks/convergence.md) on stdout; --json writes every
number. --quick: R/d up to 100 only; --resolutions N ...: other R/d (the full run takes
a few seconds on two cores: one band is one label-setting relaxation).
"""
from __future__ import annotations

import argparse
import datetime
import json
import math
import platform
import sys
import time
from functools import lru_cache

STENCILS = (4, 8, 16, 32, 48)
RESOLUTIONS = (25, 50, 100, 200, 400)
QUICK_RESOLUTIONS = (25, 50, 100)

#: (H/R, lam): open cases first, then the closed dome.
CASES = (
    (0.3, 1.0),
    (0.5, 1.0),
    (0.3, math.inf),
    (0.4, math.inf),
    (0.5, math.inf),
    (0.3, 0.0),
    (1.0, 1.0),
)


def _lam_str(lam: float) -> str:
    return "inf" if math.isinf(lam) else f"{lam:g}"


@lru_cache(maxsize=None)
def continuum(H_over_R: float, lam: float):
    """The continuum narrow band (cached: a few tenths of a second each)."""
    from taichi_shear.model.narrow.band import narrow_band

    return narrow_band(H_over_R, lam)


def lattice_band(H_over_R: float, lam: float, R_over_d: int, stencil: int,
                 move_cost: str = "grains") -> dict:
    """The single lattice narrow band of one case.

    Needs Taichi initialised (`taichi_shear.model.runtime.init_taichi`).

    Returns:
        dict: kind ("open" / "closed" / "bottom"), end (i, j), R_H_over_R (open, else None),
        h_axis_over_R (closed: j/(R/d); bottom: 0.0; open: None), cost (lattice units),
        dissipation (cost / R_over_d, units of R), H_lat (the lattice's own H/R).
    """
    from taichi_shear.model.engine.band_engine import BandEngine
    from taichi_shear.model.lattice import KIND_NAMES, Lattice
    from taichi_shear.model.strengths import Strengths

    lat = Lattice(H_over_R, R_over_d, stencil, lam, move_cost=move_cost)
    engine = BandEngine(lat, Strengths("constant"), 1, 1, 0, 0.0, 1, "f64",
                        want_occurrence=False, want_omega=False)
    engine.advance(1)
    out = engine.export()
    kind = KIND_NAMES[int(out["records_kind"][0, 0])]
    i, j = (int(x) for x in out["records_end"][0, 0])
    cost = float(out["records_cost"][0, 0])
    return {
        "kind": kind,
        "end": [i, j],
        "R_H_over_R": i / R_over_d if kind == "open" else None,
        "h_axis_over_R": (j / R_over_d if kind == "closed" else 0.0) if kind != "open" else None,
        "cost": cost,
        "dissipation": cost / R_over_d,
        "H_lat": lat.j_top / R_over_d,
    }


def _end_value(band_kind: str, R_H, h_axis):
    return R_H if band_kind == "open" else h_axis


def compare(H_over_R: float, lam: float, R_over_d: int, stencil: int,
            move_cost: str = "grains") -> dict:
    """Lattice band vs continuum band: signed errors of the end point and of the dissipation.

    For an open continuum band the end error is R_H_lat - R_H (a lattice band that closes
    instead gets NaN); for a closed one it is h_axis_lat - h_axis, a lattice "bottom" band
    counting as a dome of height 0 (it is the dome's lam -> 0 limit). dissipation_rel_error =
    E_lat / E - 1. The "_own_H" variants compare with the continuum at the lattice's H_lat.
    """
    lb = lattice_band(H_over_R, lam, R_over_d, stencil, move_cost)
    row = {"H_over_R": H_over_R, "lam": _lam_str(lam), "R_over_d": R_over_d, "stencil": stencil,
           "move_cost": move_cost, "lattice": lb}
    for suffix, H in (("", H_over_R), ("_own_H", lb["H_lat"])):
        nb = continuum(round(H, 12), lam)
        ref_end = _end_value(nb.kind, nb.R_H_over_R, nb.h_axis_over_R)
        if nb.kind == "open":
            lat_end = lb["R_H_over_R"]
        else:
            lat_end = lb["h_axis_over_R"]
        err = math.nan if lat_end is None else lat_end - ref_end
        row["continuum" + suffix] = {"kind": nb.kind, "H_over_R": nb.H_over_R,
                                     "R_H_over_R": nb.R_H_over_R,
                                     "h_axis_over_R": nb.h_axis_over_R,
                                     "dissipation": nb.dissipation}
        row["end_error" + suffix] = err
        row["dissipation_rel_error" + suffix] = lb["dissipation"] / nb.dissipation - 1.0
    row["kind_match"] = lb["kind"] == row["continuum"]["kind"]
    return row


def run(resolutions=RESOLUTIONS, stencils=STENCILS, cases=CASES, move_cost="grains") -> list:
    return [compare(H, lam, n, s, move_cost) for H, lam in cases for s in stencils
            for n in resolutions]


def _fmt_end(row) -> str:
    e = row["end_error"]
    mark = "" if row["kind_match"] else f" ({row['lattice']['kind']})"
    h_mark = "†" if abs(row["lattice"]["H_lat"] - row["H_over_R"]) > 1e-12 else ""
    return ("n/a" if math.isnan(e) else f"{e:+.4f}") + mark + h_mark


def markdown(rows: list, resolutions, stencils) -> str:
    """One table per case: cells 'end error / dissipation relative error (%)'."""
    lines = []
    by_case = {}
    for r in rows:
        by_case.setdefault((r["H_over_R"], r["lam"]), []).append(r)
    for (H, lam), rs in by_case.items():
        c = rs[0]["continuum"]
        end_name = "R_H/R" if c["kind"] == "open" else "h_axis/R"
        end_ref = c["R_H_over_R"] if c["kind"] == "open" else c["h_axis_over_R"]
        lines.append(f"#### H/R = {H:g}, λ = {lam}: continuum {c['kind']}, {end_name} = "
                     f"{end_ref:.5f}, E = {c['dissipation']:.6f}")
        lines.append("")
        lines.append(f"Cells: {end_name} error (lattice − continuum) / dissipation relative "
                     "error E_lat/E − 1.")
        lines.append("")
        lines.append("| stencil | " + " | ".join(f"R/d = {n}" for n in resolutions) + " |")
        lines.append("|---|" + "---|" * len(resolutions))
        for s in stencils:
            cells = []
            for n in resolutions:
                r = next(x for x in rs if x["stencil"] == s and x["R_over_d"] == n)
                cells.append(f"{_fmt_end(r)} / {100 * r['dissipation_rel_error']:+.3f} %")
            lines.append(f"| {s} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def summary_markdown(rows: list, resolutions, stencils) -> str:
    """The summary table: per stencil and R/d, max |R_H error| over the open cases, the range
    of dissipation errors (nominal and own H), and the closed dome's errors."""
    lines = ["| stencil | R/d | max \\|ΔR_H/R\\| | ΔE/E (nominal H) | ΔE/E (own H_lat) | "
             "closed: Δh_axis/R | closed: ΔE/E |", "|---|---|---|---|---|---|---|"]
    pct = lambda v: f"{100 * v:+.2f} %"  # noqa: E731
    for s in stencils:
        for n in resolutions:
            rs = [r for r in rows if r["stencil"] == s and r["R_over_d"] == n]
            op = [r for r in rs if r["continuum"]["kind"] == "open"]
            cl = [r for r in rs if r["continuum"]["kind"] != "open"]
            end = max(abs(r["end_error"]) for r in op)
            e_nom = [r["dissipation_rel_error"] for r in op]
            e_own = [r["dissipation_rel_error_own_H"] for r in op]
            cells = [f"{end:.4f}", f"{pct(min(e_nom))} … {pct(max(e_nom))}",
                     f"{pct(min(e_own))} … {pct(max(e_own))}"]
            for r in cl:
                mark = "" if r["kind_match"] else f" ({r['lattice']['kind']})"
                cells += [f"{r['end_error']:+.4f}{mark}", pct(r["dissipation_rel_error"])]
            lines.append(f"| {s} | {n} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help=f"R/d in {QUICK_RESOLUTIONS} only")
    ap.add_argument("--json", metavar="OUT", help="write every number to this JSON file")
    ap.add_argument("--resolutions", metavar="N", type=int, nargs="+",
                    help=f"R/d values (default {RESOLUTIONS})")
    ap.add_argument("--move-cost", choices=("grains", "endpoints"), default="grains",
                    help="how a move pays (default grains, the package default)")
    args = ap.parse_args(argv)

    from taichi_shear.model.engine.runtime import init_taichi

    init_taichi("cpu")
    resolutions = tuple(args.resolutions or (QUICK_RESOLUTIONS if args.quick else RESOLUTIONS))
    t0 = time.perf_counter()
    rows = run(resolutions, move_cost=args.move_cost)
    seconds = time.perf_counter() - t0
    print(summary_markdown(rows, resolutions, STENCILS))
    print()
    print(markdown(rows, resolutions, STENCILS))
    print(f"({len(rows)} lattice bands and {len({(r['H_over_R'], r['lam']) for r in rows})} "
          f"cases in {seconds:.1f} s; † = the lattice's H = round(H R/d)/(R/d) differs from "
          f"the nominal H; (bottom) / (closed) = the lattice band is of another kind)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"command": " ".join(["python", "benchmarks/convergence.py"] + list(argv or sys.argv[1:])),
                       "date": datetime.date.today().isoformat(),
                       "python": sys.version.split()[0], "machine": platform.machine(),
                       "seconds": seconds, "rows": rows}, f, indent=1, allow_nan=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
