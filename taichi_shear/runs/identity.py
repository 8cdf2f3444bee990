"""A scenario's identity: which settings change a number, and how two scenarios differ.

A run directory belongs to one scenario; `fingerprint` decides whether a rerun is the same run
(resume it, or report it complete) or another one (refuse it, or replace it with --overwrite).
"""
from __future__ import annotations

import copy
import hashlib
import json
from pathlib import Path

import yaml

__all__ = ["fingerprint_of", "table_digest", "filled", "differences", "identity", "read_yaml",
           "case_count"]


def identity(resolved: dict) -> dict:
    """The settings that change a number: all but the free-text description and the thread
    count (results do not depend on it, tested), so a resume on another machine is allowed."""
    d = json.loads(json.dumps(resolved, default=str))
    d.pop("description", None)
    if isinstance(d.get("numerics"), dict):
        d["numerics"].pop("threads", None)
    return d


def fingerprint_of(resolved: dict, table: str = "") -> str:
    """sha256 of a resolved scenario's identity plus its strength table's digest (an edited
    table is another scenario)."""
    text = json.dumps(identity(resolved), sort_keys=True) + table
    return hashlib.sha256(text.encode()).hexdigest()


def filled(resolved: dict) -> dict:
    """A resolved scenario with every key of today's schema that it lacks at its default: a
    run directory written before a key existed (a new option whose default keeps the old
    behaviour) then has the identity it would have now. A key whose default changed what is
    computed names the old behaviour as its "legacy" value, which an absent key takes: such a
    directory is then another run, not today's."""
    from .scenario import SCHEMA

    out = copy.deepcopy(resolved)
    for key, spec in SCHEMA.items():
        if key not in out:
            out[key] = ({} if spec["kind"] == "section" and "default" not in spec
                        else copy.deepcopy(spec.get("default")))
        if spec["kind"] == "section" and isinstance(out[key], dict):
            for sub, sspec in spec["keys"].items():
                out[key].setdefault(sub, copy.deepcopy(sspec.get("legacy", sspec.get("default"))))
    return out


def table_digest(scenario) -> str:
    """sha256 of the scenario's strength table file ("" without one)."""
    table = scenario.fluctuations.table
    return hashlib.sha256(Path(table).read_bytes()).hexdigest() if table else ""


def differences(a: dict, b: dict, prefix="") -> list:
    """Dotted keys where two resolved scenarios differ (for the refusal message)."""
    out = []
    for k in sorted(set(a) | set(b), key=str):
        va, vb = a.get(k), b.get(k)
        if isinstance(va, dict) and isinstance(vb, dict):
            out += differences(va, vb, f"{prefix}{k}.")
        elif va != vb:
            out.append(f"{prefix}{k}")
    return out


def read_yaml(path: Path):
    """A YAML mapping from a file, or None (missing, unreadable, not a mapping, or past the
    limits of yamlcheck.bounded_compose: a run directory's scenario.yaml is not trusted to be
    small)."""
    from .yamlcheck import MAX_BYTES, bounded_compose, construct

    try:
        path = Path(path)
        if path.stat().st_size > MAX_BYTES:
            return None
        text = path.read_text()
        doc = construct(bounded_compose(text))
    except (OSError, yaml.YAMLError, UnicodeDecodeError):
        return None
    return doc if isinstance(doc, dict) else None


def case_count(resolved) -> int:
    """Cases of a resolved scenario read from disk (listed plus grid); 0 if unreadable."""
    if not isinstance(resolved, dict):
        return 0
    grid = resolved.get("grid")
    n_grid = 0
    if isinstance(grid, dict) and grid:
        n_grid = 1
        for vals in grid.values():
            n_grid *= len(vals) if isinstance(vals, list) else 1
    cases = resolved.get("cases")
    return (len(cases) if isinstance(cases, list) else 0) + n_grid
