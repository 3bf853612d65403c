"""Reading a study file: YAML -> dict -> overrides -> Study, every failure a ConfigError.

The error names the file, the field path (dotted, list items as ``[i]``) and what was expected.
"""

from __future__ import annotations

import copy
import math
import re
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError
from pydantic_core import ErrorDetails

from hevstudy.errors import ConfigError
from hevstudy.files import read_regular_file
from hevstudy.schemas.checks import check_study
from hevstudy.schemas.study import Study

#: the largest study file read [bytes]: real studies are a few kB; PyYAML parses about 1 MB/s
MAX_STUDY_FILE_BYTES = 1_000_000
#: deepest nesting of mappings and lists (with aliases expanded) [-]: real studies need 6
MAX_NESTING = 40
#: most nodes of the document with aliases expanded [-]: bounds a "billion laughs" document
MAX_NODES = 200_000
#: longest number written in a study file [characters]
MAX_NUMBER_CHARS = 40
#: largest whole number accepted anywhere [-]: beyond it a float loses whole numbers
MAX_INT = 2**53
#: longest chain of ``extends`` [-]
MAX_EXTENDS = 16


def _mark(event: Any) -> str:
    m = getattr(event, "start_mark", None)
    return f" at line {m.line + 1}, column {m.column + 1}" if m is not None else ""


def check_yaml_structure(text: str, file: str | None) -> None:
    """Bound a YAML document before it is built: nesting depth and node count with aliases
    expanded, no alias inside the node it names (a cycle), no over-long number.

    Works on PyYAML's event stream (a loop, no recursion), so a 5000-deep document or a
    "billion laughs" is refused in time linear in the text.
    """
    # one entry per open mapping/sequence: [expanded nodes, deepest level below, anchor]
    stack: list[list[Any]] = [[0, 0, None]]
    anchors: dict[str, tuple[int, int] | None] = {}  # None while the anchored node is open

    def add(nodes: int, depth: int) -> None:
        top = stack[-1]
        top[0] += nodes
        top[1] = max(top[1], depth)
        total = sum(e[0] for e in stack)
        if total > MAX_NODES:
            raise ConfigError(
                f"the document has more than {MAX_NODES} values (aliases expanded)",
                file=file,
                hint="a study file needs far fewer; is an alias repeated many times?",
            )
        if len(stack) - 1 + depth > MAX_NESTING:
            raise ConfigError(f"mappings and lists nested more than {MAX_NESTING} deep", file=file)

    try:
        for ev in yaml.parse(text, Loader=yaml.SafeLoader):
            if isinstance(ev, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
                if len(stack) > MAX_NESTING:
                    raise ConfigError(
                        f"mappings and lists nested more than {MAX_NESTING} deep{_mark(ev)}",
                        file=file,
                    )
                if ev.anchor is not None:
                    anchors[ev.anchor] = None
                stack.append([1, 0, ev.anchor])
            elif isinstance(ev, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
                nodes, depth, anchor = stack.pop()
                if anchor is not None:
                    anchors[anchor] = (nodes, depth + 1)
                add(nodes, depth + 1)
            elif isinstance(ev, yaml.ScalarEvent):
                if ev.anchor is not None:
                    anchors[ev.anchor] = (1, 0)
                v = ev.value
                if (
                    ev.style is None
                    and len(v) > MAX_NUMBER_CHARS
                    and re.fullmatch(r"[-+0-9._eE]+", v)
                ):
                    raise ConfigError(
                        f"a number with {len(v)} characters{_mark(ev)}; numbers may have "
                        f"at most {MAX_NUMBER_CHARS}",
                        file=file,
                    )
                add(1, 0)
            elif isinstance(ev, yaml.AliasEvent):
                if ev.anchor not in anchors:
                    continue  # PyYAML reports the undefined alias when it builds the document
                size = anchors[ev.anchor]
                if size is None:
                    raise ConfigError(
                        f"alias *{ev.anchor}{_mark(ev)} refers to a node that contains "
                        "it (a self-referencing alias)",
                        file=file,
                    )
                add(*size)
    except yaml.YAMLError:
        return  # the loader reports syntax errors with their line


def read_yaml_mapping(path: str | Path) -> dict[str, Any]:
    """Read a YAML file that must hold a mapping; ConfigError for every way it can be wrong.

    Bounded: a regular file of at most ``MAX_STUDY_FILE_BYTES``, nesting, node count (aliases
    expanded) and number lengths checked before the document is built, and no NaN, infinity or
    whole number beyond ``MAX_INT`` anywhere (``check_finite``).
    """
    file = str(path)
    raw = read_regular_file(path, max_bytes=MAX_STUDY_FILE_BYTES, what="a YAML study file")
    if b"\x00" in raw:
        raise ConfigError("binary data, expected a YAML text file", file=file)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise ConfigError("not UTF-8 text, expected a YAML study file", file=file) from None
    if not text.strip():
        raise ConfigError(
            "empty file, expected a YAML mapping (name, topology, vehicle, ...)", file=file
        )
    check_yaml_structure(text, file)
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        where = ""
        mark = getattr(exc, "problem_mark", None)
        if mark is not None:
            where = f" at line {mark.line + 1}, column {mark.column + 1}"
        problem = getattr(exc, "problem", None) or "syntax error"
        raise ConfigError(f"invalid YAML{where}: {problem}", file=file) from None
    except (ValueError, OverflowError, RecursionError) as exc:  # e.g. a timestamp out of range
        raise ConfigError(f"invalid value: {str(exc)[:100]}", file=file) from None
    if data is None:
        raise ConfigError("empty document, expected a YAML mapping", file=file)
    if not isinstance(data, dict):
        raise ConfigError(
            f"the top level is a {_kind(data)}, expected a mapping (name: ..., topology: ...)",
            file=file,
        )
    check_finite(data, file)
    return data


def check_finite(data: Any, file: str | None, prefix: str = "") -> None:
    """ConfigError naming the field path of the first NaN, infinity or too large whole number
    (|n| > ``MAX_INT``) in a plain YAML tree; keys that are not strings are refused too."""
    stack: list[tuple[str, Any]] = [(prefix, data)]
    while stack:
        path, node = stack.pop()
        if isinstance(node, dict):
            for k, v in reversed(list(node.items())):
                if not isinstance(k, str):
                    raise ConfigError(
                        f"key {str(k)[:40]!r} is not a name (write it as a string)",
                        file=file,
                        path=path or None,
                    )
                stack.append((f"{path}.{k}" if path else k, v))
        elif isinstance(node, list):
            for i in reversed(range(len(node))):
                stack.append((f"{path}[{i}]", node[i]))
        elif isinstance(node, bool):
            continue
        elif isinstance(node, float) and not math.isfinite(node):
            raise ConfigError(
                f"not a finite number (got {node}); NaN and infinity are not allowed",
                file=file,
                path=path or None,
            )
        elif isinstance(node, int) and abs(node) > MAX_INT:
            raise ConfigError(
                f"whole number too large (more than {MAX_INT:.3g}); "
                "a plausible value is far smaller",
                file=file,
                path=path or None,
            )


def _kind(value: Any) -> str:
    return {list: "list", str: "string", int: "number", float: "number", bool: "boolean"}.get(
        type(value), type(value).__name__
    )


def parse_override(text: str) -> tuple[str, Any]:
    """``a.b[2].c=VALUE`` -> (path, value), the value parsed as YAML (so 3 is a number)."""
    if "=" not in text:
        raise ConfigError(f"--set {text!r}: expected PATH=VALUE, e.g. solver.soc_points=61")
    path, _, value = text.partition("=")
    path = path.strip()
    if not path:
        raise ConfigError(f"--set {text!r}: empty field path")
    where = f"--set {path}"
    check_yaml_structure(value, where)
    try:
        parsed = yaml.safe_load(value) if value.strip() else ""
    except yaml.YAMLError:
        parsed = value
    except (ValueError, OverflowError, RecursionError) as exc:
        raise ConfigError(f"invalid value: {str(exc)[:100]}", file=where) from None
    if isinstance(parsed, str) and _NUMBER.fullmatch(parsed.strip()):
        parsed = float(parsed)  # YAML 1.1 reads 1e-3 (no dot) as a string
    check_finite(parsed, "--set", path)
    return path, parsed


_NUMBER = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)")


_PATH_TOKEN = re.compile(r"([^.\[\]]+)|\[(-?\d+)\]|(\.)")


def split_path(path: str) -> list[str | int]:
    """``components.battery.cell.r[1]`` -> ['components', 'battery', 'cell', 'r', 1]."""
    parts: list[str | int] = []
    pos = 0
    expect_key = True
    for m in _PATH_TOKEN.finditer(path):
        if m.start() != pos:
            break
        pos = m.end()
        key, idx, _dot = m.groups()
        if key is not None:
            if not expect_key:
                raise ConfigError(f"field path {path!r}: missing '.' before {key!r}")
            parts.append(key)
            expect_key = False
        elif idx is not None:
            if not parts:
                raise ConfigError(f"field path {path!r}: starts with a list index")
            parts.append(int(idx))
        else:
            if expect_key:
                raise ConfigError(f"field path {path!r}: empty part")
            expect_key = True
    if pos != len(path) or expect_key or not parts:
        raise ConfigError(f"field path {path!r}: expected names joined by '.', list items as [i]")
    return parts


def set_path(data: dict[str, Any], path: str, value: Any) -> dict[str, Any]:
    """A copy of ``data`` with the field at dotted ``path`` set to ``value`` (mappings created)."""
    out = copy.deepcopy(data)
    parts = split_path(path)
    node: Any = out
    for i, key in enumerate(parts[:-1]):
        nxt = parts[i + 1]
        if isinstance(key, int):
            if not isinstance(node, list) or not (-len(node) <= key < len(node)):
                raise ConfigError(f"field path {path!r}: no list item [{key}] there")
            node = node[key]
            continue
        if not isinstance(node, dict):
            raise ConfigError(
                f"field path {path!r}: {key!r} is inside a value that is not a mapping"
            )
        if key not in node or node[key] is None:
            node[key] = [] if isinstance(nxt, int) else {}
        node = node[key]
    last = parts[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or not (-len(node) <= last < len(node)):
            raise ConfigError(f"field path {path!r}: no list item [{last}] there")
        node[last] = value
    else:
        if not isinstance(node, dict):
            raise ConfigError(f"field path {path!r}: the parent of {last!r} is not a mapping")
        node[last] = value
    return out


def get_path(data: Any, path: str) -> Any:
    """The value at a dotted field path of a plain dict, KeyError if absent."""
    node = data
    for key in split_path(path):
        if isinstance(key, int):
            node = node[key]
        else:
            if not isinstance(node, dict) or key not in node:
                raise KeyError(path)
            node = node[key]
    return node


def format_loc(loc: tuple[Any, ...], data: Any) -> str:
    """Turn a pydantic error location into a field path, dropping union tags pydantic inserts."""
    parts: list[str] = []
    node = data
    for item in loc:
        if isinstance(item, int) and isinstance(node, list):
            parts.append(f"[{item}]")
            node = node[item] if -len(node) <= item < len(node) else None
        elif (
            isinstance(node, dict)
            and item not in node
            and item in (node.get("type"), node.get("kind"))
        ):
            continue  # a discriminated-union tag pydantic inserts into the location
        elif isinstance(node, dict) and item in node:
            parts.append(("." if parts else "") + str(item))
            node = node[item]
        elif isinstance(node, dict) and not _is_tag(item):
            # a missing or unknown key: it belongs in the path
            parts.append(("." if parts else "") + str(item))
            node = None
        elif node is None and not _is_tag(item):
            parts.append(("." if parts else "") + str(item))
        # else: a union tag (e.g. 'battery', 'float', 'ScaleRange') that is not a key: skip
    return "".join(parts) or "(top level)"


def _is_tag(item: Any) -> bool:
    s = str(item)
    return s[:1].isupper() or s in {"float", "int", "str", "bool", "list", "dict"} or "[" in s


def describe_validation_error(exc: ValidationError, data: Any, file: str | None) -> ConfigError:
    """One ConfigError listing every problem pydantic found, with field paths."""
    lines: list[str] = []
    seen: set[str] = set()
    first_path = None
    for err in exc.errors(include_url=False):
        path = format_loc(tuple(err["loc"]), data)
        msg = _message(err)
        line = f"{path}: {msg}"
        if line in seen:
            continue
        seen.add(line)
        first_path = first_path or path
        lines.append(line)
    if len(lines) == 1:
        return ConfigError(lines[0].split(": ", 1)[1], file=file, path=first_path)
    shown = lines[:12]
    more = f"\n  ... and {len(lines) - 12} more" if len(lines) > 12 else ""
    body = f"{len(lines)} problems:\n  " + "\n  ".join(shown) + more
    return ConfigError(body, file=file)


def _message(err: ErrorDetails) -> str:
    typ = err.get("type", "")
    msg = str(err.get("msg", "invalid value"))
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, ") :]
    inp = err.get("input")
    if typ == "extra_forbidden":
        return "unknown field (not part of the study format; see `hevstudy schema`)"
    if typ == "missing":
        return "required field is missing"
    if typ in {"union_tag_invalid", "union_tag_not_found"}:
        ctx = err.get("ctx") or {}
        tags = ctx.get("expected_tags", "")
        return f"{msg}" if not tags else f"unknown or missing kind/type; expected one of {tags}"
    if inp is not None and not isinstance(inp, (dict, list)):
        shown = repr(inp)
        if len(shown) > 60:
            shown = f"{shown[:40]}... ({len(str(inp))} characters)"
        return f"{msg} (got {shown})"
    if isinstance(inp, list):
        return f"{msg} (got a list)"
    if isinstance(inp, dict) and typ not in {"value_error", "assertion_error"}:
        return f"{msg} (got a mapping)"
    return msg


def build_study(
    data: dict[str, Any], *, file: str | None = None, base_dir: Path | None = None
) -> Study:
    """Validate a plain dict as a Study, then run the cross-field checks."""
    if data.get("sweep") == []:
        raise ConfigError(
            "an empty list of sweeps gives no job; omit sweep for one job", file=file, path="sweep"
        )
    try:
        study = Study.model_validate(data)
    except ValidationError as exc:
        raise describe_validation_error(exc, data, file) from None
    check_study(study, file=file, base_dir=base_dir)
    return study


def deep_merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over`` on top of ``base``: mappings merge key by key, anything else is replaced; a
    mapping whose ``type`` differs from the base mapping's ``type`` replaces it whole (a
    component of another kind keeps none of the base one's fields)."""
    out = copy.deepcopy(base)
    for key, value in over.items():
        old = out.get(key)
        if isinstance(value, dict) and isinstance(old, dict) and not _other_type(old, value):
            out[key] = deep_merge(old, value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def _other_type(base: dict[str, Any], over: dict[str, Any]) -> bool:
    """Both mappings name a ``type`` and the types differ."""
    return "type" in base and "type" in over and over["type"] != base["type"]


def read_study_mapping(path: str | Path, _chain: tuple[Path, ...] = ()) -> dict[str, Any]:
    """A study file as a dict, with ``extends: OTHER.yaml`` resolved (relative to the file).

    The file's own keys are merged over the extended study's (mappings key by key, lists and
    values replaced, a mapping of another ``type`` replaced whole: ``deep_merge``), so a sweep
    study can add only its ``sweep`` to a base case.
    """
    data = read_yaml_mapping(path)
    if "extends" not in data:
        return data
    parent = data.pop("extends")
    here = Path(path).resolve()
    if not isinstance(parent, str) or not parent:
        raise ConfigError("expected the path of a study file", file=str(path), path="extends")
    target = (here.parent / parent).resolve()
    if target in _chain + (here,):
        raise ConfigError(f"extends {parent[:200]!r} makes a cycle", file=str(path), path="extends")
    if len(_chain) >= MAX_EXTENDS:
        raise ConfigError(
            f"more than {MAX_EXTENDS} studies extend each other", file=str(path), path="extends"
        )
    if not target.exists():
        raise ConfigError(
            f"extended study {parent[:200]!r} not found (looked at {str(target)[:200]})",
            file=str(path),
            path="extends",
        )
    if not target.is_file():
        raise ConfigError(
            f"extended study {parent[:200]!r} is not a regular file (a folder, device or pipe)",
            file=str(path),
            path="extends",
        )
    base = read_study_mapping(target, _chain + (here,))
    cycle = base.get("cycle")
    if (
        isinstance(cycle, dict)
        and isinstance(cycle.get("file"), str)
        and not Path(cycle["file"]).is_absolute()
    ):
        # a cycle file of the extended study is relative to that study's folder
        cycle["file"] = str((target.parent / cycle["file"]).resolve())
    return deep_merge(base, data)


def load_study_data(path: str | Path, overrides: list[str] | None = None) -> dict[str, Any]:
    """The study file as a plain dict with ``extends`` and ``--set`` overrides applied (not yet
    validated)."""
    data = read_study_mapping(path)
    for text in overrides or []:
        key, value = parse_override(text)
        data = set_path(data, key, value)
    return data


def load_study(path: str | Path, overrides: list[str] | None = None) -> Study:
    """Read, override and validate a study file. Raises ConfigError naming file and field path."""
    data = load_study_data(path, overrides)
    return build_study(data, file=str(path), base_dir=Path(path).resolve().parent)
