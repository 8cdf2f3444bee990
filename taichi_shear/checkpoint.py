"""A run directory's life: stage, keep each finished case, checkpoint the running one, resume
after a kill, refuse to replace another run, move the results in at the end.

    DIR/summary.json, scenario.yaml, provenance.json, cases/, renders/   a complete run
    DIR/.partial/                     the run in progress (one per directory)
        fingerprint                   identity of the scenario being run (see `fingerprint`)
        scenario.yaml                 that scenario, resolved
        cases/NNN.npz                 arrays of each finished case
        entries/NNN.json              its summary entry and timing: case NNN is done iff this exists
        checkpoint.npz, .json         the running case's engine state (and kept animation bands)
        summary.json, provenance.json, renders/, COMPLETE    written at the end, then moved in

Every file is written atomically (results.atomic_write), so whatever instant a run is killed
at, each file in .partial is either whole or absent. Running the same scenario into the same
DIR again picks up there: finished cases are kept, the running case continues from its
checkpoint (the engine's whole state, so the numbers are those of an uninterrupted run), and
the rest runs. The run directory is locked (flock) while a run writes it.

The final move replaces the outputs of the run DIR held before (if any) name by name, after
the new run has completed; a kill during the move is finished by the next run (COMPLETE lists
what to move, and each step is repeatable).
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import yaml

from .results import atomic_write, read_json, save_npz, write_json

__all__ = ["RunDir", "RunDirError", "CaseCheckpoint", "fingerprint", "STAGE", "OUTPUTS",
           "CHECKPOINT_SECONDS"]

STAGE = ".partial"
#: What a run writes into DIR; a new run replaces all of these (and nothing else).
OUTPUTS = ("summary.json", "scenario.yaml", "provenance.json", "fits.json", "cases", "renders")
#: Default seconds between two checkpoints of the running case. Time, not chunks: a chunk takes
#: from milliseconds (R/d = 20) to seconds (R/d = 400), and a checkpoint costs a copy of the
#: engine's arrays (a few ms to ~0.1 s), so at most this much compute is lost to a kill.
CHECKPOINT_SECONDS = 30.0


class RunDirError(ValueError):
    """A run directory this run must not write (another scenario's results, a run in progress):
    one line saying what is there and how to proceed; exit status 2."""


def notice(message: str):
    """One line for the user on stderr (stdout is for results)."""
    print(f"taichi-shear: {message}", file=sys.stderr, flush=True)


# --- identity of a scenario ------------------------------------------------------------------
def _identity(resolved: dict) -> dict:
    """The settings that change a number: all but the free-text description and the thread
    count (results do not depend on it, tested), so a resume on another machine is allowed."""
    d = json.loads(json.dumps(resolved, default=str))
    d.pop("description", None)
    if isinstance(d.get("numerics"), dict):
        d["numerics"].pop("threads", None)
    return d


def _fingerprint_resolved(resolved: dict, table_digest: str = "") -> str:
    text = json.dumps(_identity(resolved), sort_keys=True) + table_digest
    return hashlib.sha256(text.encode()).hexdigest()


def _filled(resolved: dict) -> dict:
    """A resolved scenario with every key of today's schema that it lacks at its default: a
    run directory written before a key existed (a new option whose default keeps the old
    behaviour) then has the identity it would have now."""
    import copy

    from .scenario import SCHEMA

    out = copy.deepcopy(resolved)
    for key, spec in SCHEMA.items():
        if key not in out:
            out[key] = ({} if spec["kind"] == "section" and "default" not in spec
                        else copy.deepcopy(spec.get("default")))
        if spec["kind"] == "section" and isinstance(out[key], dict):
            for sub, sspec in spec["keys"].items():
                out[key].setdefault(sub, copy.deepcopy(sspec.get("default")))
    return out


def _table_digest(scenario) -> str:
    """sha256 of the scenario's strength table file ("" without one)."""
    table = scenario.settings["fluctuations"]["table"]
    return hashlib.sha256(Path(table).read_bytes()).hexdigest() if table else ""


def fingerprint(scenario) -> str:
    """sha256 of the resolved scenario (settings and cases; see `_identity`), plus the contents
    of a strength table file, so an edited table is another scenario."""
    return _fingerprint_resolved(yaml.safe_load(scenario.resolved_yaml()), _table_digest(scenario))


def _differences(a: dict, b: dict, prefix="") -> list:
    """Dotted keys where two resolved scenarios differ (for the refusal message)."""
    out = []
    for k in sorted(set(a) | set(b), key=str):
        va, vb = a.get(k), b.get(k)
        if isinstance(va, dict) and isinstance(vb, dict):
            out += _differences(va, vb, f"{prefix}{k}.")
        elif va != vb:
            out.append(f"{prefix}{k}")
    return out


def _read_yaml(path: Path):
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError, UnicodeDecodeError):
        return None
    return doc if isinstance(doc, dict) else None


# --- the running case's checkpoint ------------------------------------------------------------
class CaseCheckpoint:
    """The running case's engine state on disk: saved every `every_s` seconds of compute, and
    at once when a stop was requested (Ctrl-C, SIGTERM), after which the run stops.

    `simulate` calls `load()` once and `after_chunk(state_fn)` after every chunk; `state_fn()`
    returns {"engine": BandEngine.get_state(), "sample": kept bands, "seconds": compute so far}.
    """

    def __init__(self, stage: Path, index: int, case, keep_bands: int,
                 every_s: float = CHECKPOINT_SECONDS, stop: dict | None = None):
        self.path = Path(stage) / "checkpoint.npz"
        self.info = Path(stage) / "checkpoint.json"
        self.index = index
        self.total_steps = case.burn_in + case.bands
        # What the state belongs to: a checkpoint of any other case (or keep) is not loaded.
        self.key = json.dumps({"index": index, "case": case.to_json(), "keep_bands": keep_bands},
                              sort_keys=True)
        self.every_s = float(every_s)
        self.stop = stop if stop is not None else {"requested": False}
        self._last = time.monotonic()

    def load(self) -> dict | None:
        """The saved state of this case, or None (none saved, another case's, or unreadable:
        then the case starts over, which gives the same numbers, only later)."""
        if not self.path.exists():
            return None
        try:
            with np.load(self.path, allow_pickle=False) as z:
                if str(z["key"]) != self.key:
                    return None
                engine = {k[len("engine."):]: z[k] for k in z.files if k.startswith("engine.")}
                lengths = z["sample_len"]
                sample = [z["sample"][i, :n].copy() for i, n in enumerate(lengths)]
                seconds = float(z["seconds"])
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as err:
            notice(f"{self.path}: unreadable checkpoint ({type(err).__name__}); case {self.index} "
                   "starts over")
            return None
        return {"engine": engine, "sample": sample, "seconds": seconds}

    def after_chunk(self, state_fn):
        """Save when due or when a stop was requested; then stop if one was."""
        if self.stop["requested"] or time.monotonic() - self._last >= self.every_s:
            self.save(state_fn())
            self._last = time.monotonic()
        if self.stop["requested"]:
            raise KeyboardInterrupt

    def save(self, state: dict):
        sample = state["sample"]
        L = max((len(p) for p in sample), default=1)
        padded = np.full((len(sample), L, 2), -1, dtype=np.int32)
        for k, p in enumerate(sample):
            padded[k, :len(p)] = p
        arrays = {"key": np.array(self.key), "seconds": np.array(float(state["seconds"])),
                  "sample": padded, "sample_len": np.array([len(p) for p in sample], dtype=np.int64)}
        arrays.update({f"engine.{k}": np.asarray(v) for k, v in state["engine"].items()})
        save_npz(self.path, arrays, compress=False)      # speed over size: it is rewritten
        write_json(self.info, {"case": self.index, "steps": int(state["engine"]["steps"]),
                               "total_steps": self.total_steps})

    def clear(self):
        for p in (self.info, self.path):
            p.unlink(missing_ok=True)


# --- the run directory -----------------------------------------------------------------------
class RunDir:
    """One run's view of its run directory.

    Args:
        out_dir: the run directory.
        scenario: the Scenario being run.
        overwrite: replace the results of another scenario in out_dir (once this run has
            completed), and discard an interrupted run of another scenario.
    """

    def __init__(self, out_dir, scenario, overwrite: bool = False):
        self.out = Path(out_dir)
        self.stage = self.out / STAGE
        self.scenario = scenario
        self.resolved = yaml.safe_load(scenario.resolved_yaml())
        self.table_digest = _table_digest(scenario)
        self.fingerprint = _fingerprint_resolved(self.resolved, self.table_digest)
        self.overwrite = overwrite
        self.n_cases = len(scenario.case_controls())
        self._fd = None

    # --- deciding what to do ---
    def open(self) -> str:
        """Lock the directory and decide.

        Returns:
            "complete": out_dir already holds this scenario's complete results (nothing to run);
            "resume": an interrupted run of this scenario is continued; "new": a fresh start.
        Raises:
            RunDirError: out_dir holds another scenario's results or interrupted run (and not
            overwrite), is being written by another run, or is not a directory.
        """
        if self.out.exists() and not self.out.is_dir():
            raise RunDirError(f"{self.out}: exists and is not a directory; choose another --out")
        try:
            self.out.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise RunDirError(f"{self.out}: cannot create the run directory ({err.strerror})") from None
        self._lock()
        stage_fp = self._stage_fingerprint()
        if stage_fp is not None and stage_fp != self.fingerprint and self._same_as_now(
                _read_yaml(self.stage / "scenario.yaml")):
            # staged by a version without some of today's keys, at their defaults: the same run
            (self.stage / "fingerprint").write_text(self.fingerprint + "\n")
            stage_fp = self.fingerprint
        if stage_fp == self.fingerprint and (self.stage / "COMPLETE").exists():
            self._move_in()          # the previous run was killed while moving its results in
            return "complete"
        final = self._final()
        if final is not None and final["fingerprint"] == self.fingerprint and not self.overwrite:
            return "complete"
        other_final = final is not None and final["fingerprint"] != self.fingerprint
        other_stage = stage_fp is not None and stage_fp != self.fingerprint
        if (other_final or other_stage) and not self.overwrite:
            held = [final["what"]] if other_final else []
            held += [self._stage_what()] if other_stage else []
            if other_stage:
                how = ("rerun that scenario to resume it, or pass --overwrite to discard it"
                       + (" and replace the results once this run has completed" if other_final else ""))
            else:
                how = ("pass --overwrite to replace them once this run has completed (they stay "
                       "until then)")
            raise RunDirError(f"{self.out}: holds {' and '.join(held)}; {how}, or choose another "
                              "--out")
        if other_stage:
            shutil.rmtree(self.stage)
            stage_fp = None
        if stage_fp == self.fingerprint:
            return "resume"
        self._new_stage()
        return "new"

    def close(self):
        if self._fd is not None:
            os.close(self._fd)       # releases the flock
            self._fd = None

    def _lock(self):
        import fcntl

        fd = os.open(self.out, os.O_RDONLY)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise RunDirError(f"{self.out}: another taichi-shear run is writing this directory; "
                              "wait for it to end, or choose another --out") from None
        self._fd = fd

    def _stage_fingerprint(self):
        """The staged run's fingerprint; None if there is none. A stage without one (a run
        killed while creating it) holds nothing: it is removed."""
        shutil.rmtree(self.out / (STAGE + ".new"), ignore_errors=True)
        if not self.stage.exists():
            return None
        try:
            return (self.stage / "fingerprint").read_text().strip()
        except OSError:
            shutil.rmtree(self.stage, ignore_errors=True)
            return None

    def _same_as_now(self, resolved) -> bool:
        """Whether a resolved scenario on disk is this run's, once the keys it lacks take
        today's defaults."""
        if not isinstance(resolved, dict):
            return False
        return _fingerprint_resolved(yaml.safe_load(yaml.safe_dump(_filled(resolved))),
                                     self.table_digest) == self.fingerprint

    def _describe(self, resolved, what):
        name = resolved.get("name") if resolved else None
        if resolved is None:
            return what
        if name != self.scenario.name:
            return f"{what} of scenario {name!r}"
        diff = _differences(_identity(resolved), _identity(self.resolved))
        shown = ", ".join(diff[:4]) + (", ..." if len(diff) > 4 else "")
        return f"{what} of scenario {name!r} with other settings ({shown or 'the strength table'})"

    def _final(self):
        """What out_dir holds now: None (no results) or {"fingerprint", "what"}."""
        present = [n for n in OUTPUTS if (self.out / n).exists()]
        if not present:
            return None
        resolved = _read_yaml(self.out / "scenario.yaml")
        if resolved is None or not (self.out / "summary.json").exists():
            shown = ", ".join(n + ("/" if (self.out / n).is_dir() else "") for n in present)
            return {"fingerprint": "?", "what": f"results of another run ({shown})"}
        try:
            fp = read_json(self.out / "provenance.json").get("scenario_fingerprint")
        except (OSError, ValueError, AttributeError):
            fp = None
        if fp is None:       # a run directory written before fingerprints
            fp = _fingerprint_resolved(resolved)
        if fp != self.fingerprint and self._same_as_now(resolved):
            fp = self.fingerprint     # written before some of today's keys (at their defaults)
        n = len(resolved.get("cases") or []) + _grid_size(resolved.get("grid"))
        return {"fingerprint": fp, "what": self._describe(resolved, f"the complete results ({n} cases)")}

    def _stage_what(self):
        resolved = _read_yaml(self.stage / "scenario.yaml")
        done = len(list((self.stage / "entries").glob("*.json")))
        n = "?" if resolved is None else len(resolved.get("cases") or []) + _grid_size(resolved.get("grid"))
        return self._describe(resolved, f"an interrupted run ({done} of {n} cases done)")

    def _new_stage(self):
        new = self.out / (STAGE + ".new")
        shutil.rmtree(new, ignore_errors=True)
        (new / "cases").mkdir(parents=True)
        (new / "entries").mkdir()
        (new / "scenario.yaml").write_text(self.scenario.resolved_yaml())
        (new / "fingerprint").write_text(self.fingerprint + "\n")
        os.replace(new, self.stage)       # the stage appears whole, with its fingerprint

    # --- cases ---
    def done(self, k: int) -> bool:
        return self._entry_path(k).exists()

    def n_done(self) -> int:
        return sum(self.done(k) for k in range(self.n_cases))

    def _entry_path(self, k: int) -> Path:
        return self.stage / "entries" / f"{k:03d}.json"

    def case_path(self, k: int) -> Path:
        return self.stage / "cases" / f"{k:03d}.npz"

    def record(self, k: int) -> dict:
        """{"entry": summary entry, "timing": {...}, "arch": str} of a finished case."""
        return read_json(self._entry_path(k))

    def finish_case(self, k: int, record: dict):
        """Mark case k done (its arrays, if any, are already saved); drops its checkpoint."""
        write_json(self._entry_path(k), record)
        info = self.checkpoint_info()
        if info is not None and info.get("case") == k:
            (self.stage / "checkpoint.json").unlink(missing_ok=True)
            (self.stage / "checkpoint.npz").unlink(missing_ok=True)

    def checkpoint(self, k: int, case, keep_bands: int, every_s: float, stop: dict) -> CaseCheckpoint:
        return CaseCheckpoint(self.stage, k, case, keep_bands, every_s, stop)

    def checkpoint_info(self) -> dict | None:
        try:
            return read_json(self.stage / "checkpoint.json")
        except (OSError, ValueError):
            return None

    # --- the end ---
    def write(self, name: str, obj):
        """A JSON file of the run into the stage (summary.json, provenance.json)."""
        write_json(self.stage / name, obj)

    def commit(self):
        """Move the staged results into out_dir, replacing what was there, and drop the stage."""
        text = self.scenario.resolved_yaml().encode()
        atomic_write(self.stage / "scenario.yaml", lambda f: f.write(text))
        provided = [n for n in OUTPUTS if (self.stage / n).exists()]
        write_json(self.stage / "COMPLETE", {"outputs": provided})
        self._move_in()

    def _move_in(self):
        # Repeatable: each name is either still staged (replace the old one with it) or already
        # moved; names this run does not provide are the old run's and are removed.
        provided = read_json(self.stage / "COMPLETE")["outputs"]
        for name in OUTPUTS:
            src, dst = self.stage / name, self.out / name
            if name in provided and not src.exists():
                continue
            if dst.is_dir() and not dst.is_symlink():
                shutil.rmtree(dst)
            elif dst.exists() or dst.is_symlink():
                dst.unlink()
            if name in provided:
                os.replace(src, dst)
        shutil.rmtree(self.stage)


def _grid_size(grid) -> int:
    if not isinstance(grid, dict) or not grid:
        return 0
    n = 1
    for vals in grid.values():
        n *= len(vals) if isinstance(vals, list) else 1
    return n
