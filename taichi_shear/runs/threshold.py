"""`taichi-shear threshold`'s folder: each lam's transition refined into one directory.

    DIR/transitions.json   the finder's result, with the fingerprint of what it was run with
    DIR/.rows/*.json       every row case, cached as it finishes (a rerun replays them)

Lighter than a scenario's run directory (rundir.py): one result file, replaced only by the
same settings' result or with --overwrite; the row cases are keyed by their whole Case, so
other settings never reuse a number. The folder must be a run's own (rundir.check_out_dir).
"""
from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

from ..results import read_json, write_json
from . import compute
from .folders import RunDirError, check_confined, check_out_dir
from ..study.transition import RowCache, find_transitions

__all__ = ["threshold_into"]


def _fingerprint(base, lams, settings) -> str:
    ident = {"base": {k: v for k, v in base.to_json().items()
                      if k not in ("H_over_R", "g", "P", "lam")},
             "lams": [str(x) for x in lams], "settings": settings.__dict__}
    return hashlib.sha256(json.dumps(ident, sort_keys=True, default=str).encode()).hexdigest()


def threshold_into(scenario, settings, out: Path, overwrite: bool = False,
                   show_progress: bool = True) -> dict:
    """Run (or replay) the finder for the scenario's transition lams into `out`.

    Returns:
        the transitions.json dict.
    Raises:
        RunDirError: out is not a folder a run may use, or holds other settings' result.
        RunInterrupted: Ctrl-C; the finished row cases are kept.
    """
    out = Path(out)
    check_out_dir(out)
    if out.exists() and not out.is_dir():
        raise RunDirError(f"--out {out}: exists and is not a folder")
    check_confined(out)            # .rows and transitions.json are never links
    base = scenario.cases()[0]
    lams = scenario.transition_lams()
    fp = _fingerprint(base, lams, settings)
    target = out / "transitions.json"
    if target.is_file() and not overwrite:
        try:
            old = read_json(target).get("fingerprint")
        except (ValueError, UnicodeDecodeError, AttributeError):
            old = None
        if old != fp:
            raise RunDirError(f"{target} holds the transitions of other settings; choose "
                              "another --out, or --overwrite to replace it")
    from tqdm import tqdm

    bar = tqdm(total=None, unit="case", disable=not show_progress, file=sys.stderr,
               dynamic_ncols=True, desc="transitions")

    def on_case(case, counts):
        bar.set_postfix_str(f"lam={case.to_json()['lam']}, H/R={case.H_over_R:.3g}: "
                            f"{sum(counts['k'])}/{sum(counts['n'])} open")
        bar.update(1)

    try:
        result = find_transitions(base, lams, settings, runner=compute.row_counts,
                                  cache=RowCache(out / ".rows"), on_case=on_case)
    except KeyboardInterrupt:
        from .runner import RunInterrupted

        raise RunInterrupted(f"interrupted; the finished row cases are kept in {out / '.rows'}: "
                             "run the same command again to resume") from None
    finally:
        bar.close()
    result["fingerprint"] = fp
    result["scenario"] = scenario.name
    write_json(target, result)
    return result
