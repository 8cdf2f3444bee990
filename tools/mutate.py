"""Mutation testing of the pure-Python core: how many small code changes do the tests catch?

Each mutant is one small change to one module (a comparison flipped or loosened, an operator
swapped, a constant moved by one, a truth value or string changed, ``and``/``or`` swapped, a
``not`` or a unary minus dropped, a returned value replaced by None). A mutant is *killed* when
the module's focused tests fail on it, *survives* when they pass, and a *timeout* (the tests ran
past three times their clean time) counts as killed. A mutant in a statement the focused tests never
execute survives without being run (marked "not run").

Usage::

    python tools/mutate.py runs/schema.py [--tests tests/runs/test_scenario.py ...]
                           [--tree DIR] [--json OUT] [--only LINE,LINE] [--sample N --seed S]

The mutants run against a copy of the working tree (``--tree``, default: a fresh copy under
/tmp), never the checkout itself, so that nobody else's test run ever imports a mutant. One
parent process imports the heavy libraries (numpy, scipy, taichi, matplotlib, hypothesis,
pytest) once; each mutant runs in a forked child that serves the mutated source for the target
module through an import hook and calls ``pytest.main`` on the focused tests (``-x -n 0``).
"""
from __future__ import annotations

import argparse
import ast
import copy
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# The focused tests of each module: the test files that exercise it directly, and a -k
# expression leaving out their tests of minutes (whole runs, which a focused test replaces).
LAWS = (["tests/study/test_laws.py"], None)
FOCUSED = {
    # the run directory's and resume tests (test_rundir.py, test_resume.py) take minutes a run:
    # the manifest's own unit tests and the continuum-model runs of test_confine.py instead
    "runs/manifest.py": (["tests/runs/test_manifest_units.py", "tests/runs/test_confine.py"],
                         "test_manifest_units or outside_reason or hostile"),
    # the run directory: its unit tests on the narrow model and the branch tests (test_rundir.py
    # and test_resume.py take minutes a clean run)
    "runs/rundir.py": (["tests/runs/test_rundir_units.py", "tests/runs/test_rundir_branches.py",
                        "tests/runs/test_confine.py"], None),
    "runs/yamlcheck.py": (["tests/runs/test_yamlcheck_units.py", "tests/runs/test_duplicate_keys.py",
                           "tests/runs/test_scenario.py", "tests/runs/test_input_checks.py",
                           "tests/runs/test_fuzz.py"],
                          "not narrow and not command_line and not target_on_an_observable "
                          "and not shipped_scenarios and not runs_the and not scenario_runs"),
    "runs/schema.py": (["tests/runs/test_schema_units.py", "tests/runs/test_scenario.py",
                        "tests/runs/test_scenario_layers.py", "tests/runs/test_input_checks.py",
                        "tests/runs/test_fuzz.py",
                        "tests/docs/test_docs.py::test_every_schema_key_has_a_meaning",
                        "tests/docs/test_docs.py::test_the_reference_reflects_a_changed_schema"],
                       "not narrow and not command_line and not target_on_an_observable "
                       "and not shipped_scenarios and not runs_the and not scenario_runs"),
    "study/laws/least_squares.py": LAWS,
    "study/laws/logistic.py": LAWS,
    "study/laws/position.py": LAWS,
    "study/laws/width.py": LAWS,
    "study/laws/counts.py": LAWS,
    "study/laws/axial.py": LAWS,
    "study/laws/result.py": LAWS,
    "study/laws/summary.py": LAWS,
    "model/observables.py": (["tests/model/test_observables.py"], "not independent_runs"),
    "study/transition.py": (["tests/study/test_transition.py"],
                            "not deterministic_threshold_within_one_row"),
}

PRELOAD = ["numpy", "scipy", "scipy.optimize", "scipy.stats", "scipy.sparse.csgraph", "yaml",
           "taichi", "matplotlib", "matplotlib.pyplot", "hypothesis", "pytest", "xdist",
           "imageio", "tqdm"]

CMP_SWAP = {ast.Lt: ast.LtE, ast.LtE: ast.Lt, ast.Gt: ast.GtE, ast.GtE: ast.Gt,
            ast.Eq: ast.NotEq, ast.NotEq: ast.Eq, ast.In: ast.NotIn, ast.NotIn: ast.In,
            ast.Is: ast.IsNot, ast.IsNot: ast.Is}
BIN_SWAP = {ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div, ast.Div: ast.Mult,
            ast.FloorDiv: ast.Div, ast.Mod: ast.FloorDiv, ast.Pow: ast.Mult}


def _skipped_nodes(tree):
    """Nodes never mutated: docstrings, annotations, and everything under them."""
    skip = set()

    def mark(node):
        for sub in ast.walk(node):
            skip.add(id(sub))

    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
                    and isinstance(body[0].value.value, str):
                mark(body[0])
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.returns:
            mark(node.returns)
        if isinstance(node, ast.arg) and node.annotation:
            mark(node.annotation)
        if isinstance(node, ast.AnnAssign):
            mark(node.annotation)
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            mark(node)
        # a schema's "doc" texts are documentation, not behaviour
        if isinstance(node, ast.Dict):
            for k, v in zip(node.keys, node.values):
                if isinstance(k, ast.Constant) and k.value == "doc":
                    mark(v)
        if isinstance(node, ast.keyword) and node.arg == "doc":
            mark(node.value)
        # __all__ lists names, not behaviour
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "__all__"
                                                for t in node.targets):
            mark(node)
    return skip


def _statement_lines(tree):
    """id(node) -> the first line of the statement holding it (what coverage reports)."""
    lines = {}

    def visit(node, stmt_line):
        if isinstance(node, ast.stmt):
            stmt_line = node.lineno
        lines[id(node)] = stmt_line
        for child in ast.iter_child_nodes(node):
            visit(child, stmt_line)
    visit(tree, 0)
    return lines


def mutation_points(tree):
    """(node index in ast.walk order, kind, description, line, statement line) of every
    mutant of the tree."""
    skip = _skipped_nodes(tree)
    stmt = _statement_lines(tree)
    points = []
    for idx, node in enumerate(ast.walk(tree)):
        if id(node) in skip:
            continue
        line = (getattr(node, "lineno", 0), stmt[id(node)])
        if isinstance(node, ast.Compare):
            for k, op in enumerate(node.ops):
                if type(op) in CMP_SWAP:
                    points.append((idx, ("cmp", k), f"{type(op).__name__} -> "
                                   f"{CMP_SWAP[type(op)].__name__}", line))
        elif isinstance(node, ast.BinOp) and type(node.op) in BIN_SWAP:
            points.append((idx, ("bin",), f"{type(node.op).__name__} -> "
                           f"{BIN_SWAP[type(node.op)].__name__}", line))
        elif isinstance(node, ast.AugAssign) and type(node.op) in BIN_SWAP:
            points.append((idx, ("aug",), f"{type(node.op).__name__}= -> "
                           f"{BIN_SWAP[type(node.op)].__name__}=", line))
        elif isinstance(node, ast.BoolOp):
            points.append((idx, ("bool",), "and <-> or", line))
        elif isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.Not, ast.USub)):
            points.append((idx, ("unary",), f"drop {type(node.op).__name__}", line))
        elif isinstance(node, ast.Constant):
            v = node.value
            if isinstance(v, bool):
                points.append((idx, ("const",), f"{v} -> {not v}", line))
            elif isinstance(v, (int, float)) and not isinstance(v, bool):
                points.append((idx, ("const",), f"{v!r} -> {v + 1!r}", line))
            elif isinstance(v, str) and v:
                points.append((idx, ("const",), f"{v[:20]!r} -> 'XX..XX'", line))
        elif isinstance(node, ast.Return) and node.value is not None and not (
                isinstance(node.value, ast.Constant) and node.value.value is None):
            points.append((idx, ("return",), "return None", line))
    return points


def mutate(tree, point):
    """A deep copy of the tree with the one mutation of point applied."""
    new = copy.deepcopy(tree)
    idx, kind = point[0], point[1]
    node = list(ast.walk(new))[idx]
    if kind[0] == "cmp":
        node.ops[kind[1]] = CMP_SWAP[type(node.ops[kind[1]])]()
    elif kind[0] in ("bin", "aug"):
        node.op = BIN_SWAP[type(node.op)]()
    elif kind[0] == "bool":
        node.op = ast.Or() if isinstance(node.op, ast.And) else ast.And()
    elif kind[0] == "unary":
        return _replace(new, node, node.operand)
    elif kind[0] == "const":
        v = node.value
        node.value = (not v) if isinstance(v, bool) else (
            v + 1 if isinstance(v, (int, float)) else f"XX{v}XX")
    elif kind[0] == "return":
        node.value = ast.Constant(None)
    return new


def _replace(tree, old, new_node):
    for parent in ast.walk(tree):
        for field, value in ast.iter_fields(parent):
            if value is old:
                setattr(parent, field, new_node)
                return tree
            if isinstance(value, list):
                for i, item in enumerate(value):
                    if item is old:
                        value[i] = new_node
                        return tree
    raise AssertionError("node not found")


class _Serve:
    """Import hook: the target module's code is the mutated source."""

    def __init__(self, name, path, source):
        self.name, self.path, self.source = name, path, source

    def find_spec(self, fullname, path=None, target=None):
        import importlib.util

        if fullname != self.name:
            return None
        spec = importlib.util.spec_from_file_location(fullname, self.path, loader=self,
                                                      submodule_search_locations=None)
        if self.path.endswith("__init__.py"):
            spec.submodule_search_locations = [os.path.dirname(self.path)]
        return spec

    def create_module(self, spec):
        return None

    def exec_module(self, module):
        exec(compile(self.source, self.path, "exec"), module.__dict__)


def run_tests(tree_dir, tests, module_name=None, module_path=None, source=None, timeout=None,
              extra=()):
    """pytest on the focused tests in a forked child: 'killed', 'survived' or 'timeout'."""
    pid = os.fork()
    if pid == 0:
        os.chdir(tree_dir)
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 1)
            os.dup2(devnull, 2)
            if source is not None:
                sys.meta_path.insert(0, _Serve(module_name, module_path, source))
            import pytest
            code = pytest.main(["-q", "-x", "-n", "0", "-p", "no:cacheprovider", "-p",
                                "no:randomly", *extra, *tests])
        except BaseException:
            code = 99
        os._exit(int(code))
    start = time.monotonic()
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            code = os.waitstatus_to_exitcode(status)
            return ("survived" if code == 0 else "killed"), time.monotonic() - start, code
        if timeout and time.monotonic() - start > timeout:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            return "timeout", time.monotonic() - start, None
        time.sleep(0.05)


def executed_lines(tree_dir, tests, rel, extra=()):
    """The target module's lines that the focused tests execute (coverage in a subprocess)."""
    data = Path(tempfile.mkdtemp()) / "cov.json"
    subprocess.run([sys.executable, "-m", "pytest", "-q", "-n", "0", "-p", "no:cacheprovider",
                    "--cov=taichi_shear", "--cov-report", f"json:{data}", *extra, *tests],
                   cwd=tree_dir, env=dict(os.environ, PYTHONPATH=str(tree_dir)),
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    report = json.loads(data.read_text())
    for name, info in report["files"].items():
        if name.endswith(rel):
            return set(info["executed_lines"])
    return set()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("module", help="path under taichi_shear/, e.g. runs/schema.py")
    ap.add_argument("--tests", nargs="*", help="focused tests (default: the module's in FOCUSED)")
    ap.add_argument("--tree", help="copy of the working tree to run in (default: a fresh copy)")
    ap.add_argument("--json", help="write every mutant's outcome here")
    ap.add_argument("--only", help="only the mutants on these lines (comma-separated)")
    ap.add_argument("--sample", type=int, help="a random sample of this many mutants")
    ap.add_argument("--seed", type=int, default=1, help="the sample's seed (default 1)")
    args = ap.parse_args(argv)

    tests, select = (args.tests, None) if args.tests else FOCUSED[args.module]
    extra = ("-k", select) if select else ()
    if args.tree:
        tree_dir = Path(args.tree).resolve()
    else:
        tree_dir = Path(tempfile.mkdtemp(prefix="mutate-"))
        for part in ["taichi_shear", "tests", "benchmarks", "scenarios", "pyproject.toml"]:
            src = ROOT / part
            (shutil.copytree if src.is_dir() else shutil.copy)(
                src, tree_dir / part, **({"ignore": shutil.ignore_patterns("__pycache__")}
                                          if src.is_dir() else {}))
    sys.path.insert(0, str(tree_dir))
    os.environ["PYTHONPATH"] = str(tree_dir)
    os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
    for name in PRELOAD:
        try:
            __import__(name)
        except ImportError:
            pass

    rel = args.module
    path = tree_dir / "taichi_shear" / rel
    module_name = "taichi_shear." + rel[:-3].replace("/", ".")
    if module_name.endswith(".__init__"):
        module_name = module_name[: -len(".__init__")]
    source = path.read_text()
    tree = ast.parse(source)
    points = mutation_points(tree)
    if args.only:
        lines = {int(x) for x in args.only.split(",")}
        points = [p for p in points if p[3][0] in lines]
    total = len(points)
    if args.sample and args.sample < len(points):
        import random

        points = sorted(random.Random(args.seed).sample(points, args.sample), key=lambda p: p[0])

    outcome, clean_time, code = run_tests(tree_dir, tests, extra=extra)
    if outcome != "survived":
        sys.exit(f"the focused tests fail on the clean tree (exit {code}): {tests}")
    covered = executed_lines(tree_dir, tests, rel, extra)
    timeout = 3 * clean_time + 10
    print(f"{rel}: {len(points)} of {total} mutants, clean tests {clean_time:.1f} s, "
          f"{len(covered)} lines executed", flush=True)

    results = []
    for n, point in enumerate(points, 1):
        idx, kind, desc, (line, stmt_line) = point
        if stmt_line not in covered:
            status, took = "survived (not run)", 0.0
        else:
            try:
                mutant = ast.unparse(ast.fix_missing_locations(mutate(tree, point)))
            except Exception as err:  # an unparseable mutant is no mutant
                print(f"  skip line {line}: {desc}: {err}")
                continue
            status, took, _ = run_tests(tree_dir, tests, module_name, str(path), mutant,
                                        timeout=timeout, extra=extra)
        results.append({"line": line, "mutation": desc, "status": status, "seconds": round(took, 1)})
        if status.startswith("survived"):
            print(f"  [{n}/{len(points)}] SURVIVED line {line}: {desc} {status[8:]}", flush=True)
    killed = sum(r["status"] in ("killed", "timeout") for r in results)
    score = killed / len(results) if results else float("nan")
    print(f"{rel}: {killed}/{len(results)} killed, score {score:.1%}", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps({"module": rel, "tests": tests, "select": select,
                                               "killed": killed, "mutants": len(results),
                                               "of": total, "score": score,
                                               "results": results}, indent=1))


if __name__ == "__main__":
    main()
