"""The documentation stays true to the code.

- The scenario reference is generated from the schema: a Sphinx build of that page holds every
  key of ``taichi_shear.runs.schema.SCHEMA``, with its meaning and default.
- The code examples marked runnable (an HTML comment ``<!-- runnable -->`` right before a
  ```python block, whose printed output is the next ```text block) run, and print what the page
  says they print. All the examples run in one process (one Taichi start-up), each page in a
  namespace of its own, in page order.
"""
from __future__ import annotations

import html
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
DOCS = REPO / "docs"
MARK = "<!-- runnable -->"
FENCE = re.compile(r"^```(\w*)\s*$")


def runnable_blocks(path: Path) -> list:
    """(line, code, expected output) of every runnable block of a Markdown file.

    Raises:
        AssertionError: a marked block that is not a ```python block followed by a ```text
            block.
    """
    lines = path.read_text(encoding="utf-8").splitlines()
    blocks = []
    i = 0
    while i < len(lines):
        if lines[i].strip() != MARK:
            i += 1
            continue
        start = i + 1
        assert FENCE.match(lines[start]) and lines[start].strip() == "```python", \
            f"{path}:{start + 1}: {MARK} must be followed by a ```python block"
        code, i = _fenced(lines, start)
        while i < len(lines) and not lines[i].startswith("```"):
            i += 1
        assert i < len(lines) and lines[i].strip() == "```text", \
            f"{path}:{start + 1}: a runnable block needs its output as the next ```text block"
        expected, i = _fenced(lines, i)
        blocks.append((start + 1, code, expected))
    return blocks


def _fenced(lines, start):
    """The body of the fenced block opening at `start`, and the line after its closing fence."""
    body = []
    i = start + 1
    while lines[i].strip() != "```":
        body.append(lines[i])
        i += 1
    return "\n".join(body) + "\n", i + 1


def documented_pages() -> list:
    return sorted(DOCS.rglob("*.md")) + [REPO / "README.md"]


def all_blocks() -> list:
    out = []
    for page in documented_pages():
        if "_build" in page.parts:
            continue
        for line, code, expected in runnable_blocks(page):
            out.append((str(page.relative_to(REPO)), line, code, expected))
    return out


BLOCKS = all_blocks()

_RUNNER = r"""
import contextlib, io, json, sys, traceback
blocks = json.load(sys.stdin)
namespaces, outputs = {}, []
for page, line, code in blocks:
    buffer = io.StringIO()
    try:
        with contextlib.redirect_stdout(buffer):
            exec(compile(code, f"{page}:{line}", "exec"), namespaces.setdefault(page, {}))
    except BaseException:
        buffer.write("RAISED\n" + traceback.format_exc())
    outputs.append(buffer.getvalue())
json.dump(outputs, sys.__stdout__)
"""


@pytest.fixture(scope="module")
def printed():
    """What each runnable block printed, run from the repository root."""
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON", PYTHONPATH=str(REPO))
    payload = json.dumps([[page, line, code] for page, line, code, _ in BLOCKS])
    done = subprocess.run([sys.executable, "-c", _RUNNER], input=payload, cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    # Taichi prints its banner on stdout at import; the outputs are the last line's JSON
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_the_docs_have_runnable_examples_with_their_output():
    pages = {page for page, *_ in BLOCKS}
    assert len(BLOCKS) >= 6, BLOCKS
    assert {"docs/tutorial/python.md", "README.md"} <= pages


@pytest.mark.parametrize("index", range(len(BLOCKS)),
                         ids=[f"{page}:{line}" for page, line, _, _ in BLOCKS])
def test_a_runnable_example_prints_what_the_page_says(printed, index):
    page, line, code, expected = BLOCKS[index]
    assert printed[index] == expected, (
        f"{page}:{line} printed\n{printed[index]}\nbut the page says\n{expected}")


def test_a_marked_block_without_its_output_is_refused(tmp_path):
    page = tmp_path / "page.md"
    page.write_text(f"{MARK}\n```python\nprint(1)\n```\n\nno output block\n")
    with pytest.raises(AssertionError, match="needs its output"):
        runnable_blocks(page)


# --- the scenario reference ---------------------------------------------------------------
def schema_keys(schema=None, prefix="") -> list:
    """Every dotted key of the schema, sections and their keys."""
    if schema is None:
        from taichi_shear.runs.schema import SCHEMA as schema
    keys = []
    for key, spec in schema.items():
        keys.append((prefix + key, spec))
        if spec["kind"] == "section":
            keys += schema_keys(spec["keys"], prefix + key + ".")
    return keys


def test_every_schema_key_has_a_meaning():
    missing = [key for key, spec in schema_keys() if not spec.get("doc", "").strip()]
    assert not missing


@pytest.fixture(scope="module")
def scenario_reference_html(tmp_path_factory):
    """The scenario reference page built by Sphinx with the docs' own conf.py and extension
    (that page alone: a few seconds)."""
    pytest.importorskip("sphinx")
    pytest.importorskip("myst_parser")
    src = tmp_path_factory.mktemp("docs_src")
    shutil.copy(DOCS / "conf.py", src / "conf.py")
    shutil.copytree(DOCS / "_ext", src / "_ext")
    shutil.copy(DOCS / "reference" / "scenario.md", src / "index.md")
    out = tmp_path_factory.mktemp("docs_html")
    done = subprocess.run([sys.executable, "-m", "sphinx", "-b", "html", "-q", str(src), str(out)],
                          cwd=REPO, capture_output=True, text=True, timeout=300,
                          env=dict(os.environ, TI_SKIP_VERSION_CHECK="ON"))
    assert done.returncode == 0, done.stderr[-3000:]
    return (out / "index.html").read_text(encoding="utf-8")


def _table_rows(page: str) -> dict:
    """{first cell text: the row's cells} of the generated reference table."""
    table = page[page.index("generated-reference"):]
    table = table[:table.index("</table>")]
    rows = {}
    for row in re.findall(r"<tr.*?</tr>", table, flags=re.S):
        cells = [html.unescape(re.sub(r"<[^>]+>", "", c)).strip()
                 for c in re.findall(r"<t[dh].*?</t[dh]>", row, flags=re.S)]
        rows[cells[0]] = cells
    return rows


def test_every_schema_key_is_in_the_generated_scenario_reference(scenario_reference_html):
    rows = _table_rows(scenario_reference_html)
    keys = schema_keys()
    assert len(keys) > 40
    for key, spec in keys:
        assert key in rows, f"{key} is not in the scenario reference"
        cells = rows[key]
        assert " ".join(spec["doc"].split()) in " ".join(cells[4].split()), key
        if spec.get("required"):
            assert cells[2] == "required", key
        elif spec["kind"] in ("int", "num") and spec.get("default") is not None:
            assert float(cells[2]) == spec["default"], key
        if spec["kind"] == "enum":
            assert all(str(v) in cells[3] for v in spec["values"]), key


def test_the_reference_reflects_a_changed_schema(monkeypatch):
    """The rows are read from the schema at build time, not from a copy of it."""
    sys.path.insert(0, str(DOCS / "_ext"))
    try:
        import schema_reference
    finally:
        sys.path.remove(str(DOCS / "_ext"))
    import taichi_shear.runs.schema as schema

    extra = {"kind": "int", "lo": 1, "hi": 9, "default": 3, "doc": "a key added here"}
    monkeypatch.setitem(schema.SCHEMA, "an_added_key", extra)
    rows = {row[0]: row for row in schema_reference.schema_rows()}
    assert rows["an_added_key"] == ("an_added_key", "integer", "3", "in [1, 9]",
                                    "a key added here")
