"""A run directory's life: stage, keep each finished case (verified), checkpoint the running
one, resume after a kill, refuse to replace another run, move the results in at the end.

    DIR/summary.json, scenario.yaml, provenance.json, fits.json, cases/, renders/
    DIR/manifest.json                 every file above that the tool wrote (manifest.py)
    DIR/.partial/                     the run in progress (one per directory)
        fingerprint                   identity of the scenario being run (identity.py)
        scenario.yaml                 that scenario, resolved
        cases/NNN.npz                 arrays of each finished case
        entries/NNN.json              its summary entry, timing, the fingerprint and the
                                      checksum of its arrays: case NNN is kept iff this is
                                      readable and its arrays match it
        checkpoint.npz, .json         the running case's engine state (checkpoint.py)
        transitions/*.json            row cases of the transition finder
        summary.json, provenance.json, fits.json, renders/, COMPLETE   written at the end

Every file is written atomically (results.atomic_write), so a kill leaves each file whole or
absent; damage from outside (a truncated copy, a deleted file) is caught by the checksums:
a kept case is verified when the run resumes and again before the results move in, and a
missing or damaged one is computed again (one line says which and why). A damaged
fingerprint is recovered from the staged scenario or from the entries.

Removing: the stage's own files are known by name (`STAGE_FILES`), the results' by the
manifest; nothing else in DIR is ever deleted, and no folder is removed with what is in it.
"""
from __future__ import annotations

import os
import re
from pathlib import Path

import yaml

from .checkpoint import CaseCheckpoint
from .folders import (STAGE, STAGE_FILES, RunDirError, check_confined, check_out_dir, is_run_dir,
                      remove_stage)
from .identity import (case_count, differences, filled, fingerprint_of, identity, read_yaml,
                       table_digest)
from .manifest import (ManifestError, digest, install, legacy_files, read_manifest,
                       missing_names, read_missing, remove_files, vouched, write_manifest)
from ..results import NPZ_DAMAGE, atomic_write, load_case, read_json, save_npz, write_json
from ..texts import notice

__all__ = ["RunDir", "OUTPUTS"]

#: The top-level names a run writes into DIR (files and folders).
OUTPUTS = ("summary.json", "scenario.yaml", "provenance.json", "fits.json", "cases", "renders")
_HEX64 = re.compile(r"[0-9a-f]{64}")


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
        self.table_digest = table_digest(scenario)
        self.fingerprint = fingerprint_of(self.resolved, self.table_digest)
        self.overwrite = overwrite
        self.n_cases = len(scenario.case_controls())
        self.lattice_model = scenario.model != "narrow"
        #: figures of complete results found missing or changed (`open`): to be drawn again
        self.stale_renders: list = []
        #: figures the complete results asked for that failed to draw: to be drawn again
        self.missing_figures: list = []
        self._kept: set = set()
        self._fd = None

    # --- deciding what to do ---
    def open(self) -> str:
        """Lock the directory and decide.

        Returns:
            "complete": out_dir already holds this scenario's complete results (nothing to run);
            "resume": an interrupted run of this scenario is continued; "new": a fresh start.
        Raises:
            RunDirError: out_dir is not a run's own folder, holds another scenario's results or
            interrupted run (and not overwrite), is being written by another run, or holds
            this scenario's results damaged since they were written.
        """
        check_out_dir(self.out)
        if self.out.exists() and not self.out.is_dir():
            raise RunDirError(f"{self.out}: exists and is not a directory; choose another --out")
        check_confined(self.out)       # before anything in it is read, written or removed
        try:
            self.out.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise RunDirError(f"{self.out}: cannot create the run directory ({err.strerror})") from None
        self._lock()
        stage_fp = self._stage_fingerprint()
        if stage_fp == self.fingerprint and (self.stage / "COMPLETE").exists():
            if self._complete() is not None:
                self._move_in()      # the previous run was killed while moving its results in
                return "complete"
            notice(f"{self.stage / 'COMPLETE'}: damaged; the run is finished again from its "
                   "kept cases")
            (self.stage / "COMPLETE").unlink()
        final = self._final()
        if final is not None and final["fingerprint"] == self.fingerprint and not self.overwrite:
            self._verify_final()
            self.missing_figures = read_missing(self.out)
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
            remove_stage(self.stage)
            stage_fp = None
        if stage_fp == self.fingerprint:
            if read_yaml(self.stage / "scenario.yaml") is None:
                self._write_stage_scenario()
            self._check_kept()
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
        """The staged run's fingerprint, recovered when its file is missing or damaged; None
        if there is no stage (or one that holds nothing: it is removed); "?" for a stage
        whose scenario cannot be told."""
        remove_stage(self.out / (STAGE + ".new"))      # a run killed while creating its stage
        if not self.stage.exists():
            return None
        try:
            fp = (self.stage / "fingerprint").read_text().strip()
        except (OSError, UnicodeDecodeError):
            fp = None
        if fp == self.fingerprint:
            return fp
        why = "missing" if fp is None else ("damaged" if not _HEX64.fullmatch(fp) else None)
        if self._same_as_now(read_yaml(self.stage / "scenario.yaml")):
            # staged by a version without some of today's keys (at their defaults), or its
            # fingerprint file was lost: the staged scenario says it is this run
            if why:
                notice(f"{self.stage / 'fingerprint'}: {why}; recovered from "
                       f"{self.stage / 'scenario.yaml'}")
            self._write_fingerprint()
            return self.fingerprint
        if why is None:
            return fp
        entry_fps = {self._entry_fingerprint(p) for p in (self.stage / "entries").glob("*.json")}
        if self.fingerprint in entry_fps:
            notice(f"{self.stage / 'fingerprint'}: {why}; recovered from the kept entries")
            self._write_fingerprint()
            return self.fingerprint
        if not entry_fps and not (self.stage / "checkpoint.npz").exists():
            remove_stage(self.stage)          # nothing computed in it: nothing to keep
            return None
        return "?"

    @staticmethod
    def _entry_fingerprint(path: Path):
        try:
            return read_json(path).get("fingerprint")
        except (OSError, ValueError, AttributeError, UnicodeDecodeError):
            return None

    def _write_fingerprint(self):
        atomic_write(self.stage / "fingerprint", lambda f: f.write((self.fingerprint + "\n").encode()))

    def _write_stage_scenario(self):
        text = self.scenario.resolved_yaml().encode()
        atomic_write(self.stage / "scenario.yaml", lambda f: f.write(text))

    def _same_as_now(self, resolved) -> bool:
        """Whether a resolved scenario on disk is this run's, once the keys it lacks take
        today's defaults."""
        if not isinstance(resolved, dict):
            return False
        return fingerprint_of(yaml.safe_load(yaml.safe_dump(filled(resolved))),
                              self.table_digest) == self.fingerprint

    def _describe(self, resolved, what):
        name = resolved.get("name") if resolved else None
        if resolved is None:
            return what
        if name != self.scenario.name:
            return f"{what} of scenario {name!r}"
        # keys the older file lacks count at their (legacy) values: only real differences
        diff = differences(identity(filled(resolved)), identity(self.resolved))
        shown = ", ".join(diff[:4]) + (", ..." if len(diff) > 4 else "")
        return f"{what} of scenario {name!r} with other settings ({shown or 'the strength table'})"

    def _final(self):
        """What out_dir holds now: None (no results) or {"fingerprint", "what"}."""
        present = [n for n in OUTPUTS if (self.out / n).exists()]
        if not present or not is_run_dir(self.out):
            return None          # no run here: what is in it is the user's, and stays
        resolved = read_yaml(self.out / "scenario.yaml")
        try:
            fp = read_json(self.out / "provenance.json").get("scenario_fingerprint")
        except (OSError, ValueError, AttributeError, UnicodeDecodeError):
            fp = None
        if resolved is None or not (self.out / "summary.json").exists():
            if fp == self.fingerprint:
                # this scenario's results, damaged: _verify_final names the damaged file
                return {"fingerprint": fp, "what": "this scenario's damaged results"}
            shown = ", ".join(n + ("/" if (self.out / n).is_dir() else "") for n in present)
            lost = [n for n in ("scenario.yaml", "summary.json")
                    if not (self.out / n).is_file() or (n == "scenario.yaml" and resolved is None)]
            return {"fingerprint": "?", "what": f"the results of a run whose {' and '.join(lost)} "
                    f"{'is' if len(lost) == 1 else 'are'} missing or unreadable ({shown}), so "
                    "it cannot be told whether they are this scenario's"}
        if fp is None:       # a run directory written before fingerprints
            fp = fingerprint_of(resolved)
        if fp != self.fingerprint and self._same_as_now(resolved):
            fp = self.fingerprint     # written before some of today's keys (at their defaults)
        n = case_count(resolved)
        return {"fingerprint": fp, "what": self._describe(resolved, f"the complete results ({n} cases)")}

    def _old_files(self) -> dict:
        """The manifest of the results out_dir holds ({} without results); a directory written
        before manifests (or with a damaged one) vouches for the tool's own names."""
        try:
            files = read_manifest(self.out)
        except ManifestError:
            files = None
        if files is not None:
            return files
        n = case_count(read_yaml(self.out / "scenario.yaml"))
        return legacy_files(self.out, max(n, self.n_cases))

    def _verify_final(self):
        """This scenario's complete results, checked against their manifest before a rerun
        calls them complete. A directory without a readable manifest is checked by reading
        every file whole, and then gets one."""
        try:
            files = read_manifest(self.out)
        except ManifestError as err:
            notice(f"{err}; the results are checked by reading them")
            files = None
        if files is None:
            bad = self._unreadable_results()
            if not bad:
                write_manifest(self.out, legacy_files(self.out, self.n_cases))
                return
        else:
            bad = [rel for rel in files if not vouched(self.out, rel, files)]
            bad += [f"cases/{k:03d}.npz" for k in range(self.n_cases) if self.lattice_model
                    and f"cases/{k:03d}.npz" not in files]
        data = [rel for rel in bad if not rel.startswith("renders/")]
        if data:
            raise RunDirError(f"{self.out / data[0]}: missing or changed since the run wrote it"
                              + (f" (and {len(data) - 1} more)" if len(data) > 1 else "")
                              + "; --overwrite recomputes the run (files taichi-shear did not "
                              "write are kept)")
        for rel in bad:
            notice(f"{self.out / rel}: missing or changed since the run drew it; drawn again")
        self.stale_renders = bad

    def _unreadable_results(self) -> list:
        bad = []
        try:
            summary = read_json(self.out / "summary.json")
            assert len(summary["cases"]) == self.n_cases
        except Exception:               # noqa: BLE001 - any damage is named, not raised
            bad.append("summary.json")
        if self.lattice_model:
            for k in range(self.n_cases):
                if not _npz_whole(self.out / "cases" / f"{k:03d}.npz"):
                    bad.append(f"cases/{k:03d}.npz")
        return bad

    def _stage_what(self):
        resolved = read_yaml(self.stage / "scenario.yaml")
        done = len(list((self.stage / "entries").glob("*.json")))
        n = "?" if resolved is None else case_count(resolved)
        return self._describe(resolved, f"an interrupted run ({done} of {n} cases done)")

    def _new_stage(self):
        new = self.out / (STAGE + ".new")
        remove_stage(new)
        (new / "cases").mkdir(parents=True)
        (new / "entries").mkdir()
        (new / "scenario.yaml").write_text(self.scenario.resolved_yaml())
        (new / "fingerprint").write_text(self.fingerprint + "\n")
        os.replace(new, self.stage)       # the stage appears whole, with its fingerprint
        self._kept = set()

    # --- cases ---
    def done(self, k: int) -> bool:
        """Whether case k is kept (finished, and verified when this run opened the stage)."""
        return k in self._kept

    def n_done(self) -> int:
        return len(self._kept)

    def _entry_path(self, k: int) -> Path:
        return self.stage / "entries" / f"{k:03d}.json"

    def case_path(self, k: int) -> Path:
        return self.stage / "cases" / f"{k:03d}.npz"

    def record(self, k: int) -> dict:
        """{"entry": summary entry, "timing": {...}, "arch": str, ...} of a kept case."""
        return read_json(self._entry_path(k))

    def keep_case(self, k: int, arrays: dict | None, record: dict):
        """Keep finished case k: its arrays (None for the narrow model), then its entry with
        the arrays' checksum and the run's fingerprint; drops its checkpoint."""
        record = dict(record, fingerprint=self.fingerprint)
        if arrays is not None:
            save_npz(self.case_path(k), arrays)
            record["arrays"] = digest(self.case_path(k))
        write_json(self._entry_path(k), record)
        self._kept.add(k)
        info = self.checkpoint_info()
        if info is not None and info.get("case") == k:
            (self.stage / "checkpoint.json").unlink(missing_ok=True)
            (self.stage / "checkpoint.npz").unlink(missing_ok=True)

    def _verify_case(self, k: int) -> str | None:
        """Why kept case k cannot be kept (None: it can). A case kept by an older version (no
        checksum in its entry) is read whole once, then given one."""
        path = self._entry_path(k)
        if not path.exists():
            return "not finished"
        try:
            record = read_json(path)
            assert isinstance(record, dict) and isinstance(record["entry"], dict)
            record["timing"], record["arch"]
        except Exception:               # noqa: BLE001 - a damaged entry is recomputed
            return f"its entry {path} is damaged"
        if record.get("fingerprint", self.fingerprint) != self.fingerprint:
            return f"its entry {path} belongs to another scenario"
        if not self.lattice_model:
            return None
        arrays = self.case_path(k)
        if not arrays.is_file():
            return f"its arrays {arrays} are missing"
        if "arrays" not in record:
            if not _npz_whole(arrays):
                return f"its arrays {arrays} are damaged"
            record["arrays"] = digest(arrays)
            write_json(path, record)
            return None
        if digest(arrays) != record["arrays"]:
            return f"its arrays {arrays} are damaged (checksum differs)"
        return None

    def _check_kept(self) -> list:
        """Verify every finished case; the damaged ones are dropped (to be computed again),
        each named in one line. Returns their indices."""
        bad = []
        self._kept = set()
        for k in range(self.n_cases):
            why = self._verify_case(k)
            if why is None:
                self._kept.add(k)
            elif why != "not finished":
                notice(f"case {k}: {why}; it is computed again")
                self._entry_path(k).unlink(missing_ok=True)
                bad.append(k)
        return bad

    def reverify(self) -> list:
        """Before the results move in: verify every kept case again (see `_check_kept`)."""
        return self._check_kept()

    def checkpoint(self, k: int, case, keep_bands: int, every_s: float, stop: dict) -> CaseCheckpoint:
        return CaseCheckpoint(self.stage, k, case, keep_bands, every_s, stop)

    def checkpoint_info(self) -> dict | None:
        try:
            return read_json(self.stage / "checkpoint.json")
        except (OSError, ValueError, UnicodeDecodeError):
            return None

    # --- the end ---
    def write(self, name: str, obj):
        """A JSON file of the run into the stage (summary.json, provenance.json)."""
        write_json(self.stage / name, obj)

    def commit(self, missing=()):
        """Move the staged results into out_dir, replacing the tool's files of the results it
        held (never another file), and drop the stage. `missing`: the figures that failed to
        draw, recorded in the manifest so that a rerun draws them."""
        self._write_stage_scenario()
        rels = [n for n in OUTPUTS[:4] if (self.stage / n).is_file()]
        if self.lattice_model:
            rels += [f"cases/{k:03d}.npz" for k in range(self.n_cases)]
        if (self.stage / "renders").is_dir():
            rels += [f"renders/{p.name}" for p in sorted((self.stage / "renders").iterdir())
                     if p.is_file() and STAGE_FILES.fullmatch(f"renders/{p.name}")]
        write_json(self.stage / "COMPLETE", {"files": {r: digest(self.stage / r) for r in rels},
                                             "missing": sorted(missing)})
        self._move_in()

    def _complete(self) -> dict | None:
        """The stage's COMPLETE: {"files": {...}, "missing": [...]}, None if unreadable."""
        try:
            doc = read_json(self.stage / "COMPLETE")
        except (OSError, ValueError, UnicodeDecodeError):
            return None
        if not isinstance(doc, dict) or not isinstance(doc.get("files"), dict):
            return None
        return {"files": doc["files"], "missing": missing_names(doc.get("missing"))}

    def _move_in(self):
        # Repeatable after a kill at any point: a name still staged is moved in, one already
        # moved is skipped; the old results' files that this run does not provide are removed
        # only while the old manifest vouches for them; the new manifest is written last.
        complete = self._complete()
        new = complete["files"]
        old = self._old_files()
        removed, left = remove_files(self.out, old, keep=set(new))
        for rel in sorted(new):
            src = self.stage / rel
            if not src.exists():
                continue
            moved = install(src, self.out, rel, old)
            if moved:
                notice(moved)
        write_manifest(self.out, new, missing=complete["missing"])
        remove_stage(self.stage)
        replaced = [r for r in old if r in new]
        if removed or replaced:
            shown = ", ".join(removed[:4]) + (", ..." if len(removed) > 4 else "")
            notice(f"{self.out}: replaced {len(replaced)} file(s) of the previous results"
                   + (f" and removed {len(removed)} it no longer has ({shown})" if removed else ""))
        for rel in left:
            notice(f"{self.out / rel}: changed since the previous run wrote it; left as it is")


def _npz_whole(path: Path) -> bool:
    """Whether a case file reads whole (every member, with its CRC, and its meta)."""
    try:
        load_case(path)
        return True
    except NPZ_DAMAGE:
        return False
