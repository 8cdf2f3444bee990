"""YAML checked key by key, with line numbers: what a scenario file is read with.

A document is composed once, within bounds (`bounded_compose`: size, depth, values); its
values are built from that tree (`construct`: duplicate keys refused, plain YAML keeps the
last) and so is the line of every key (`key_lines`), so that a refusal can say "FILE:LINE:
KEY: what is allowed (got VALUE)". A spec is a dict {"kind", "default", "nullable", ...} per key; `check`
knows the generic kinds and takes the others (a schema's own) from `extra`. Nothing here
knows the scenario schema (schema.py).
"""
from __future__ import annotations

import copy
import math
import re
from pathlib import Path

import yaml

__all__ = ["CheckError", "DuplicateKey", "YamlTooBig", "MAX_BYTES", "MAX_DEPTH", "MAX_NODES",
           "bounded_compose", "construct", "yaml_load", "key_lines", "dotted", "Ctx", "num",
           "check_num", "range_text", "check", "deep_merge"]


class CheckError(ValueError):
    """A value that fails its spec: one line naming file, line (or --set), key, what is
    allowed."""


def num(lo=None, hi=None, lo_open=False, integer=False, allow_inf=False):
    """The spec of a number (an integer with integer=True) in [lo, hi] ((lo, hi] if lo_open)."""
    return {"kind": "int" if integer else "num", "lo": lo, "hi": hi, "lo_open": lo_open,
            "allow_inf": allow_inf}


class DuplicateKey(yaml.YAMLError):
    def __init__(self, key, line, first_line):
        super().__init__(f"duplicate key {key!r} (first given at line {first_line})")
        self.key, self.line, self.first_line = key, line, first_line


class UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader that refuses a key given twice in one mapping (plain YAML keeps the last)."""

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue            # '<<' merges are overridden by design
                key = self.construct_object(key_node, deep=True)
                line = key_node.start_mark.line + 1
                try:
                    if key in seen:
                        raise DuplicateKey(key, line, seen[key])
                    seen[key] = line
                except TypeError:       # an unhashable key: the base class refuses it
                    pass
        return super().construct_mapping(node, deep=deep)


# YAML 1.2 reads 1e-3, 2.5e6 and 1.5E3 as numbers; PyYAML follows YAML 1.1, which wants a dot
# and a signed exponent (1.0e-3, 1.5e+3) and reads the others as strings. A scenario reads
# them as numbers, as its writers mean them.
UniqueKeyLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."))


#: Limits no real scenario meets (the largest shipped is 3 KB, 4 levels deep, 200 nodes), so
#: that a small file cannot keep the tool busy: a 1 KB file of nested aliases expands to 10^9
#: nodes, and 10^5 nested brackets overflow the parser's stack.
MAX_BYTES = 1 << 20            # 1 MiB of YAML
MAX_DEPTH = 64                 # nested mappings and sequences
MAX_NODES = 100_000            # values once every alias is expanded where it is used


class YamlTooBig(yaml.YAMLError):
    """YAML past a limit (size, nesting or expanded size): refused before it is built."""


def bounded_compose(text: str):
    """The composed node tree of `text` (None for an empty document), refused past the limits
    before anything is built from it: the events are read first (the parser is iterative, so
    depth is counted before the recursive composer could overflow), then the node graph's
    expanded size is counted once per node (aliases shared), so checking is linear in the
    file even when its expansion is not.

    Raises:
        YamlTooBig: "... (the limit is N)": over MAX_BYTES, MAX_DEPTH or MAX_NODES, or an
            alias of itself.
        yaml.YAMLError: not valid YAML.
    """
    if len(text) > MAX_BYTES:
        raise YamlTooBig(f"{len(text)} characters of YAML (the limit is {MAX_BYTES})")
    if _flow_depth(text) > MAX_DEPTH:
        raise YamlTooBig(f"nested more than {MAX_DEPTH} levels deep (the limit is {MAX_DEPTH})")
    depth = 0
    for event in yaml.parse(text, Loader=yaml.SafeLoader):
        if isinstance(event, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
            depth += 1
            if depth > MAX_DEPTH:
                raise YamlTooBig(f"nested more than {MAX_DEPTH} levels deep (the limit is "
                                 f"{MAX_DEPTH})")
        elif isinstance(event, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
            depth -= 1
    node = yaml.compose(text, Loader=UniqueKeyLoader)
    if node is not None and _expanded_size(node) > MAX_NODES:
        raise YamlTooBig(f"more than {MAX_NODES} values once its aliases are expanded (the "
                         f"limit is {MAX_NODES}; write the values out, or use fewer aliases)")
    return node


_NOT_BRACKETS = re.compile(r"'[^'\n]*'|\"(?:[^\"\\\n]|\\.)*\"|#[^\n]*|[^\[\]{}]")


def _flow_depth(text: str) -> int:
    """The deepest nesting of [ ] and { } outside quotes and comments, read before the parser:
    PyYAML's scanner looks 1024 characters ahead at every open bracket, so a run of brackets
    costs it a second before the first event arrives."""
    import numpy as np

    brackets = np.frombuffer(_NOT_BRACKETS.sub("", text).encode("ascii"), dtype=np.uint8)
    if not brackets.size:
        return 0
    steps = np.where((brackets == ord("[")) | (brackets == ord("{")), 1, -1)
    return int(np.cumsum(steps).max())


def _children(node):
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    return []


def _expanded_size(root) -> int:
    """Nodes of the tree once every alias is expanded, counted on the graph (each node once,
    iteratively); stops counting past MAX_NODES. An alias of a node inside itself (a cycle)
    is refused."""
    size, state, stack = {}, {}, [(root, False)]
    while stack:
        node, done = stack.pop()
        key = id(node)
        if done:
            total = 1
            for child in _children(node):
                total = min(total + size[id(child)], MAX_NODES + 1)
            size[key], state[key] = total, "done"
            continue
        if state.get(key) == "done":
            continue
        if state.get(key) == "open":
            raise YamlTooBig("an alias of a node inside itself (a recursive structure)")
        state[key] = "open"
        stack.append((node, True))
        for child in _children(node):
            if state.get(id(child)) == "open":
                raise YamlTooBig("an alias of a node inside itself (a recursive structure)")
            if state.get(id(child)) != "done":
                stack.append((child, False))
    return size[id(root)]


def construct(node, loader=yaml.SafeLoader):
    """The Python value of a tree from bounded_compose, built by `loader` (a SafeLoader
    class): the text is not parsed again."""
    if node is None:
        return None
    built = loader("")
    try:
        return built.construct_document(node)
    finally:
        built.dispose()


def yaml_load(text, node=None):
    """yaml.safe_load that refuses duplicate keys (raises DuplicateKey, a YAMLError) and YAML
    past the limits (YamlTooBig, checked first by bounded_compose). `node`: the text's tree
    from bounded_compose, when the caller has composed it already."""
    return construct(bounded_compose(text) if node is None else node, UniqueKeyLoader)


def key_lines(node, prefix=(), out=None):
    """Map key paths (tuples) to 1-based line numbers from a composed YAML node tree."""
    out = {} if out is None else out
    if isinstance(node, yaml.MappingNode):
        for k, v in node.value:
            key = prefix + (k.value,)
            out[key] = k.start_mark.line + 1
            key_lines(v, key, out)
    elif isinstance(node, yaml.SequenceNode):
        for i, v in enumerate(node.value):
            out[prefix + (i,)] = v.start_mark.line + 1
            key_lines(v, prefix + (i,), out)
    return out


def dotted(path):
    s = ""
    for p in path:
        s += f"[{p}]" if isinstance(p, int) else (f".{p}" if s else str(p))
    return s


class Ctx:
    """Where a key came from: `lines` maps key paths of the file to their lines, `overrides`
    the key paths a --set assigned to the --set's own key ("sampling.bands")."""

    def __init__(self, file, lines, overrides=None, error=None):
        self.file, self.lines = file, lines
        self.error = error or CheckError
        self.overrides = {} if overrides is None else overrides

    def set_at(self, path):
        """(the --set key, its path length) whose value holds `path`, or None."""
        for n in range(len(path), 0, -1):
            key = self.overrides.get(tuple(path[:n]))
            if key is not None:
                return key, n
        return None

    def fail(self, path, message):
        path = list(path)
        by_set = self.set_at(path)            # a value from --set is blamed on the --set
        if by_set is not None:
            key, n = by_set
            inner = f"{dotted(path)}: " if n < len(path) else ""
            raise self.error(f"--set {key}: {inner}{message}")
        line = None
        for n in range(len(path), 0, -1):
            line = self.lines.get(tuple(path[:n]))
            if line:
                break
        where = f"{self.file}:{line}" if line else f"{self.file}"
        raise self.error(f"{where}: {dotted(path)}: {message}")


def check_num(ctx, path, v, spec):
    integer = spec["kind"] == "int"
    if integer and isinstance(v, float) and math.isfinite(v) and v.is_integer():
        v = int(v)              # 1e3 or 1000.0: a whole number written as a float
    if isinstance(v, str) and spec.get("allow_inf") and v.strip().lower() in ("inf", ".inf"):
        v = math.inf
    if isinstance(v, bool) or not isinstance(v, (int, float)) or (integer and not isinstance(v, int)):
        ctx.fail(path, f"must be {'an integer' if integer else 'a number'}{range_text(spec)} (got {v!r})")
    if isinstance(v, float) and (math.isnan(v) or (math.isinf(v) and not spec.get("allow_inf"))):
        ctx.fail(path, f"must be a finite number{range_text(spec)} (got {v!r})")
    lo, hi = spec.get("lo"), spec.get("hi")
    if lo is not None and (v < lo or (spec.get("lo_open") and v == lo)):
        ctx.fail(path, f"must be{range_text(spec)} (got {v!r})")
    if hi is not None and v > hi:
        ctx.fail(path, f"must be{range_text(spec)} (got {v!r})")
    return float(v) if not integer else int(v)


def range_text(spec):
    lo, hi = spec.get("lo"), spec.get("hi")
    if lo is None and hi is None:
        return ""
    if hi is None:
        return f" {'>' if spec.get('lo_open') else '>='} {lo}" + (" or inf" if spec.get("allow_inf") else "")
    left = "(" if spec.get("lo_open") else "["
    return f" in {left}{lo}, {hi}]"


def check(ctx, path, v, spec, base_dir, extra=None):
    """The value `v` at key `path` checked against `spec` (returns it normalised: ints,
    floats, resolved paths, sections with their defaults filled in), or ctx.fail. Kinds other
    than num, int, enum, name, str, path, enumlist and section are checked by extra[kind]."""
    extra = extra or {}
    kind = spec["kind"]
    if v is None and spec.get("nullable"):
        return None
    if kind in ("num", "int"):
        return check_num(ctx, path, v, spec)
    if kind == "enum":
        if v not in spec["values"] or isinstance(v, bool):
            ctx.fail(path, f"must be one of {', '.join(map(str, spec['values']))} (got {v!r})")
        return v
    if kind == "name":
        # it names the run directory renders/<name>/: '.' and '..' would be renders/ itself
        # or the working directory, so a name cannot start with a dot
        if not isinstance(v, str) or not re.fullmatch(r"[A-Za-z0-9_-][A-Za-z0-9_.-]*", v):
            ctx.fail(path, f"must be a name of letters, digits, '_', '-', '.', not starting "
                     f"with '.' (got {v!r})")
        return v
    if kind == "str":
        if not isinstance(v, str):
            ctx.fail(path, f"must be a string (got {v!r})")
        return v
    if kind == "path":
        if v is None:
            return None
        if not isinstance(v, str):
            ctx.fail(path, f"must be a file path (got {v!r})")
        p = (base_dir / v) if not Path(v).is_absolute() else Path(v)
        if not p.is_file():
            ctx.fail(path, f"file not found: {p}")
        return str(p)
    if kind == "enumlist":
        if not isinstance(v, list) or not (v or spec.get("allow_empty")):
            what = "a list" if spec.get("allow_empty") else "a non-empty list"
            ctx.fail(path, f"must be {what} of {', '.join(spec['values'])} (got {v!r})")
        for i, item in enumerate(v):
            if item not in spec["values"]:
                ctx.fail(path + [i], f"must be one of {', '.join(spec['values'])} (got {item!r})")
        return list(v)
    if kind == "section":
        if not isinstance(v, dict):
            ctx.fail(path, f"must be a mapping with keys {', '.join(spec['keys'])} (got {v!r})")
        out = {}
        for k in v:
            if k not in spec["keys"]:
                ctx.fail(path + [k], f"unknown key; allowed: {', '.join(spec['keys'])}")
        for k, sub in spec["keys"].items():
            out[k] = check(ctx, path + [k], v[k], sub, base_dir, extra) if k in v \
                else sub.get("default")
        return out
    if kind in extra:
        return extra[kind](ctx, path, v, spec, base_dir)
    raise AssertionError(kind)


def deep_merge(base, over):
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out
