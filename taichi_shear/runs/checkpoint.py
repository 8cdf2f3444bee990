"""The running case's checkpoint: its engine state (and kept animation bands) on disk.

    DIR/.partial/checkpoint.npz, checkpoint.json

Saved every CHECKPOINT_SECONDS of compute and at once when a stop is requested (Ctrl-C,
SIGTERM); a rerun continues the case from it, with the numbers of an uninterrupted run. The
run directory around it is rundir.py's.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from ..results import NPZ_DAMAGE, check_npz, save_npz, write_json
from ..texts import notice

__all__ = ["CaseCheckpoint", "CHECKPOINT_SECONDS"]

#: Default seconds between two checkpoints of the running case. Time, not chunks: a chunk takes
#: from milliseconds (R/d = 20) to seconds (R/d = 400), and a checkpoint costs a copy of the
#: engine's arrays (a few ms to ~0.1 s), so at most this much compute is lost to a kill.
CHECKPOINT_SECONDS = 30.0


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

    def _read(self):
        """Every array of this case's saved state, read whole (each member's CRC checked), or
        None (none saved, or another case's). Raises what a damaged file raises."""
        if not self.path.exists():
            return None
        check_npz(self.path)
        with np.load(self.path, allow_pickle=False) as z:
            if str(z["key"]) != self.key:
                return None
            return {name: z[name] for name in z.files}

    def load(self) -> dict | None:
        """The saved state of this case, or None (none saved, another case's, or unreadable:
        then the case starts over, which gives the same numbers, only later)."""
        try:
            z = self._read()
        except NPZ_DAMAGE as err:
            notice(f"{self.path}: unreadable checkpoint ({type(err).__name__}); case {self.index} "
                   "starts over")
            return None
        if z is None:
            return None
        engine = {k[len("engine."):]: v for k, v in z.items() if k.startswith("engine.")}
        sample = [z["sample"][i, :n].copy() for i, n in enumerate(z["sample_len"])]
        return {"engine": engine, "sample": sample, "seconds": float(z["seconds"])}

    def saved_steps(self) -> int | None:
        """Bands per replica done in this case's saved state; None when there is none this case
        can continue from (it then starts over). What a resume announces, so it never promises
        a checkpoint that `load` will refuse."""
        try:
            z = self._read()
            return None if z is None else int(z["engine.steps"])
        except NPZ_DAMAGE:
            return None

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
