"""Sphinx directives that write reference tables from the code at build time.

``scenario-keys`` renders every key of the scenario schema (``taichi_shear.runs.schema.SCHEMA``)
with its type, default, allowed values and meaning; ``case-keys`` the keys of one case;
``accuracy-levels`` the settings and stated errors of each accuracy level
(``taichi_shear.model.accuracy``). The tables are built from the same dictionaries that check a
scenario, so the reference cannot drift from what the program accepts.
"""
from __future__ import annotations

import math

from docutils import nodes
from docutils.parsers.rst import Directive

__all__ = ["setup", "schema_rows", "case_rows", "level_rows"]

_KIND_NAMES = {
    "int": "integer", "num": "number", "enum": "one of", "name": "name", "str": "string",
    "path": "file path", "enumlist": "list of", "section": "mapping", "cases": "list of cases",
    "grid": "mapping of lists", "lams": "list of numbers", "presets": "mapping of scenarios",
    "layers": "list of layers",
}


def _literal(value) -> str:
    """A default as it is written in YAML."""
    if value is None:
        return "null"
    if value is True or value is False:
        return "true" if value else "false"
    if isinstance(value, float) and math.isinf(value):
        return "inf"
    if isinstance(value, str):
        return value if value else '""'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_literal(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {_literal(v)}" for k, v in value.items()) + "}"
    return repr(value)


def _range(spec) -> str:
    """The allowed values of a spec, in words."""
    from taichi_shear.runs.yamlcheck import range_text

    kind = spec["kind"]
    if kind in ("int", "num"):
        text = range_text(spec).strip()
        if spec.get("allow_inf") and spec.get("hi") is None and spec.get("lo") is None:
            text = "any, or inf"
        return text or "any finite number"
    if kind in ("enum", "enumlist"):
        return ", ".join(_literal(v) for v in spec["values"])
    if kind == "name":
        return "letters, digits, _ - . (not starting with .)"
    return ""


def schema_rows(schema=None, prefix=""):
    """One row (key, type, default, allowed, meaning) per key of the schema, sections first
    with their own keys after them, in the schema's order."""
    if schema is None:
        from taichi_shear.runs.schema import SCHEMA as schema
    rows = []
    for key, spec in schema.items():
        dotted = prefix + key
        kind = spec["kind"]
        if spec.get("required"):
            default = "required"
        elif kind == "section" and "default" not in spec:
            default = "(its keys' defaults)"
        else:
            default = _literal(spec.get("default"))
        allowed = _range(spec)
        if spec.get("nullable") and default != "null":
            allowed = (allowed + ", or null") if allowed else "null"
        rows.append((dotted, _KIND_NAMES[kind], default, allowed, spec.get("doc", "")))
        if kind == "section":
            rows += schema_rows(spec["keys"], dotted + ".")
    return rows


def case_rows():
    """One row (key, type, allowed) per key of a case (``cases:`` and ``grid:``)."""
    from taichi_shear.runs.schema import CASE_KEYS

    return [(key, _KIND_NAMES[spec["kind"]], _range(spec)) for key, spec in CASE_KEYS.items()]


def level_rows():
    """One row per accuracy level: its name, knobs and stated errors of R_H/R and W_H/R."""
    from taichi_shear.model.accuracy import DEFAULT_LEVEL, KNOBS, LEVELS, STATED_ERRORS

    rows = []
    for level, knobs in LEVELS.items():
        name = level + (" (default)" if level == DEFAULT_LEVEL else "")
        r_err, w_err = STATED_ERRORS[level]
        rows.append((name, *(str(knobs[k]) for k in KNOBS), str(r_err), str(w_err)))
    return rows


def _table(header, rows, widths, literal_columns=()):
    """A docutils table node with a header row; `literal_columns` are set as code."""
    table = nodes.table(classes=["generated-reference", "colwidths-given"])
    group = nodes.tgroup(cols=len(header))
    table += group
    for width in widths:
        group += nodes.colspec(colwidth=width)

    def row_node(cells, header_row=False):
        row = nodes.row()
        for i, text in enumerate(cells):
            entry = nodes.entry()
            para = nodes.paragraph()
            if text and i in literal_columns and not header_row:
                para += nodes.literal(text=text)
            else:
                para += nodes.Text(text)
            entry += para
            row += entry
        return row

    head = nodes.thead()
    head += row_node(header, header_row=True)
    group += head
    body = nodes.tbody()
    for cells in rows:
        body += row_node(cells)
    group += body
    return table


class ScenarioKeys(Directive):
    """Every scenario key from the schema."""

    def run(self):
        return [_table(("key", "type", "default", "allowed", "meaning"), schema_rows(),
                       (23, 10, 15, 17, 35), literal_columns=(0, 2))]


class CaseKeys(Directive):
    """The keys of one case."""

    def run(self):
        return [_table(("key", "type", "allowed"), case_rows(), (20, 20, 60),
                       literal_columns=(0,))]


class AccuracyLevels(Directive):
    """The accuracy levels' knobs and stated errors."""

    def run(self):
        from taichi_shear.model.accuracy import KNOBS

        header = ("accuracy", *KNOBS, "stated error R_H/R", "stated error W_H/R")
        return [_table(header, level_rows(), (16,) + (10,) * len(KNOBS) + (14, 14),
                       literal_columns=(0,))]


def setup(app):
    app.add_directive("scenario-keys", ScenarioKeys)
    app.add_directive("case-keys", CaseKeys)
    app.add_directive("accuracy-levels", AccuracyLevels)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
