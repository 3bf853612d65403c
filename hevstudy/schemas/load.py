"""Reading a study file: YAML -> dict -> overrides -> Study, every failure a ConfigError.

The error names the file, the field path (dotted, list items as ``[i]``) and what was expected.
"""

from __future__ import annotations

import copy
import math
import os
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError
from pydantic_core import ErrorDetails

from hevstudy.errors import ConfigError
from hevstudy.files import read_regular_file
from hevstudy.schemas.checks import check_study
from hevstudy.schemas.study import MAX_PATH_CHARS, Study

#: the largest study file read [bytes]: real studies are a few kB; PyYAML parses about 1 MB/s
MAX_STUDY_FILE_BYTES = 1_000_000
#: deepest nesting of mappings and lists (with aliases expanded) [-]: real studies need 6
MAX_NESTING = 40
#: most nodes of the document with aliases expanded [-]: bounds a "billion laughs" document
MAX_NODES = 200_000
#: the deepest nesting of a plain tree check_finite walks (a study is a few levels deep)
MAX_DEPTH = 1000
#: longest number written in a study file [characters]
MAX_NUMBER_CHARS = 40
#: largest whole number accepted anywhere [-]: beyond it a float loses whole numbers
MAX_INT = 2**53
#: longest chain of ``extends`` [-]
MAX_EXTENDS = 16
#: longest ``--set`` value [characters]: as much as a study file
MAX_SET_CHARS = MAX_STUDY_FILE_BYTES
#: longest field path shown in a message [characters]
SHOWN_PATH_CHARS = 120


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


#: what a study's YAML holds: mappings, lists, strings, numbers, booleans and null; these tags
#: build other Python types (dates, bytes, sets, pairs) that no study field takes
_REFUSED_TAGS = ("timestamp", "binary", "set", "omap", "pairs")
_BOOL_WORDS = {"true", "false"}


class YamlRefused(yaml.constructor.ConstructorError):
    """A YAML form refused on purpose (a duplicate key, a YAML 1.1 surprise), with a hint."""

    def __init__(self, problem: str, mark: Any, hint: str) -> None:
        super().__init__(None, None, problem, mark)
        self.hint = hint


def _at(node: yaml.Node) -> str:
    m = node.start_mark
    return f"line {m.line + 1}, column {m.column + 1}"


class StrictLoader(yaml.SafeLoader):
    """PyYAML's SafeLoader, refusing what it would read as something other than what was
    written (docs/study-format.md, "What the loader refuses"):

    - a key given twice in one mapping (YAML keeps the last one silently): both lines named;
    - the YAML 1.1 number forms a reader takes for something else: base 60 (``23:20`` is 1400),
      digits joined by ``_`` (``1_000``), a leading 0 (``010`` is 8, octal), ``0x``/``0b``;
    - ``yes``/``no``/``on``/``off`` (YAML 1.1 booleans, strings in YAML 1.2);
    - the tags that build dates, bytes, sets and pairs (``!!timestamp``, ``!!binary``, ...).

    A date written plainly (``2024-05-01``) stays a string, and ``1e3`` (YAML 1.1: a string)
    is the number 1000, as in YAML 1.2.
    """

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        # before the merge keys (<<) are flattened: a key merged from an alias and then given
        # is an override, not a duplicate
        if isinstance(node, yaml.MappingNode):
            seen: dict[Any, yaml.Node] = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge" or not isinstance(
                    key_node, yaml.ScalarNode
                ):
                    continue
                key = self.construct_object(key_node)
                try:
                    first = seen.get(key)
                except TypeError:  # an unhashable key: the base class reports it
                    continue
                if first is not None:
                    raise YamlRefused(
                        f"key {str(key)[:60]!r} is given twice in one mapping, at "
                        f"{_at(first)} and {_at(key_node)}",
                        key_node.start_mark,
                        "remove one of them: YAML would keep the last one silently",
                    )
                seen[key] = key_node
        return super().construct_mapping(node, deep=deep)

    def construct_yaml_int(self, node: yaml.ScalarNode) -> int:
        _check_number_text(node, lambda: super(StrictLoader, self).construct_yaml_int(node))
        text = str(node.value).lstrip("+-")
        kind = {"x": "hexadecimal", "b": "binary"}.get(text[1:2].lower(), "octal")
        if re.fullmatch(r"0[0-9]+|0[xXbB].*", text):
            raise YamlRefused(
                f"{str(node.value)[:40]!r} is read by YAML 1.1 as the {kind} number "
                f"{super().construct_yaml_int(node)}",
                node.start_mark,
                "write the number in decimal without leading zeros, or quote it for text",
            )
        return int(super().construct_yaml_int(node))

    def construct_yaml_float(self, node: yaml.ScalarNode) -> float:
        _check_number_text(node, lambda: super(StrictLoader, self).construct_yaml_float(node))
        return float(super().construct_yaml_float(node))

    def construct_yaml_bool(self, node: yaml.ScalarNode) -> bool:
        value = bool(super().construct_yaml_bool(node))
        if str(node.value).lower() not in _BOOL_WORDS:
            raise YamlRefused(
                f"{str(node.value)!r} is read by YAML 1.1 as the boolean "
                f"{str(value).lower()} (YAML 1.2: a string)",
                node.start_mark,
                f"write {str(value).lower()} for a yes/no field, or quote it "
                f"('{node.value}') for text",
            )
        return value


def _check_number_text(node: yaml.ScalarNode, value: Callable[[], Any]) -> None:
    """YamlRefused for a number written in base 60 or with '_' (``value()``: what YAML 1.1
    reads)."""
    text = str(node.value)
    if ":" in text:
        # the value only for a short text: a long one costs quadratic time to convert
        shown = f" {value()}" if len(text) <= MAX_NUMBER_CHARS else ""
        raise YamlRefused(
            f"{text[:40]!r} is read by YAML 1.1 as the base-60 number{shown}",
            node.start_mark,
            f"quote it ('{text[:40]}') for text, or write the number itself",
        )
    if "_" in text:
        raise YamlRefused(
            f"{text[:40]!r}: digits joined by '_' (YAML 1.1 drops them silently)",
            node.start_mark,
            f"write {text.replace('_', '')[:40]} without '_', or quote it for text",
        )


def _refuse_tag(loader: yaml.SafeLoader, node: yaml.Node) -> Any:
    tag = str(node.tag).rsplit(":", 1)[-1]
    raise YamlRefused(
        f"the tag !!{tag} is not part of the study format",
        node.start_mark,
        "remove the tag: a study holds mappings, lists, strings, numbers and booleans",
    )


StrictLoader.yaml_implicit_resolvers = {
    first: [(tag, rx) for tag, rx in rules if tag != "tag:yaml.org,2002:timestamp"]
    for first, rules in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)
StrictLoader.add_constructor("tag:yaml.org,2002:int", StrictLoader.construct_yaml_int)
StrictLoader.add_constructor("tag:yaml.org,2002:float", StrictLoader.construct_yaml_float)
StrictLoader.add_constructor("tag:yaml.org,2002:bool", StrictLoader.construct_yaml_bool)
for _tag in _REFUSED_TAGS:
    StrictLoader.add_constructor(f"tag:yaml.org,2002:{_tag}", _refuse_tag)


def refused(exc: YamlRefused, where: str | None) -> ConfigError:
    """The ConfigError of a form ``StrictLoader`` refuses: where, the line, what, the hint."""
    mark = exc.problem_mark
    at = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
    return ConfigError(f"{at}{exc.problem}", file=where, hint=exc.hint)


def load_yaml_text(text: str, where: str | None) -> Any:
    """``text`` read by ``StrictLoader``; ConfigError naming ``where`` and the line for a form
    it refuses or a syntax error."""
    try:
        return yaml.load(text, Loader=StrictLoader)  # a SafeLoader: builds no Python objects
    except YamlRefused as exc:
        raise refused(exc, where) from None
    except yaml.YAMLError as exc:
        at = ""
        mark = getattr(exc, "problem_mark", None)
        if mark is not None:
            at = f" at line {mark.line + 1}, column {mark.column + 1}"
        problem = getattr(exc, "problem", None) or "syntax error"
        raise ConfigError(f"invalid YAML{at}: {problem}", file=where) from None
    except (ValueError, OverflowError, RecursionError, TypeError) as exc:
        raise ConfigError(f"invalid value: {str(exc)[:100]}", file=where) from None


def read_yaml_mapping(path: str | Path) -> dict[str, Any]:
    """Read a YAML file that must hold a mapping; ConfigError for every way it can be wrong.

    Bounded: a regular file of at most ``MAX_STUDY_FILE_BYTES``, nesting, node count (aliases
    expanded) and number lengths checked before the document is built; read by
    ``StrictLoader`` (no duplicate key, no YAML 1.1 surprise); no NaN, infinity, whole number
    beyond ``MAX_INT`` or NUL character anywhere (``check_finite``).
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
    data = load_yaml_text(text, file)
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
    """ConfigError naming the field path of the first NaN, infinity, too large whole number
    (|n| > ``MAX_INT``) or string with a NUL character (no file name or text holds one; the OS
    refuses it in a path) in a plain YAML tree; keys that are not strings are refused too. A
    tree of more than ``MAX_NODES`` values is refused as a YAML document is (a value the
    Python API builds may share or even contain itself)."""
    stack: list[tuple[str, Any, int]] = [(prefix, data, 0)]
    seen = 0
    while stack:
        path, node, depth = stack.pop()
        seen += 1
        if seen > MAX_NODES or depth > MAX_DEPTH:
            raise ConfigError(
                f"more than {MAX_NODES} values or nested more than {MAX_DEPTH} deep (or a value "
                "that contains itself)",
                file=file,
                path=_shown(prefix) or None,
                hint="a study is far smaller: give the values, not a structure that repeats them",
            )
        if isinstance(node, dict):
            for k, v in reversed(list(node.items())):
                if not isinstance(k, str):
                    raise ConfigError(
                        f"key {str(k)[:40]!r} is not a name (write it as a string)",
                        file=file,
                        path=path or None,
                    )
                if "\x00" in k:
                    raise ConfigError(
                        "a key holds a NUL character", file=file, path=_shown(path) or None
                    )
                stack.append((f"{path}.{k}" if path else k, v, depth + 1))
        elif isinstance(node, list):
            for i in reversed(range(len(node))):
                stack.append((f"{path}[{i}]", node[i], depth + 1))
        elif isinstance(node, bool):
            continue
        elif isinstance(node, str) and "\x00" in node:
            raise ConfigError(
                "the value holds a NUL character", file=file, path=_shown(path) or None
            )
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


def _shown(path: str) -> str:
    """A field path cut for a message (a hostile one may be thousands of characters long)."""
    return path if len(path) <= SHOWN_PATH_CHARS else path[:SHOWN_PATH_CHARS] + "..."


def _kind(value: Any) -> str:
    return {list: "list", str: "string", int: "number", float: "number", bool: "boolean"}.get(
        type(value), type(value).__name__
    )


def parse_override(text: str) -> tuple[str, Any]:
    """``a.b[2].c=VALUE`` -> (path, value), the value parsed as YAML (so 3 is a number)."""
    if "=" not in text:
        raise ConfigError(f"--set {text[:60]!r}: expected PATH=VALUE, e.g. solver.soc_points=61")
    path, _, value = text.partition("=")
    path = path.strip()
    if not path:
        raise ConfigError(f"--set {text[:60]!r}: empty field path")
    if len(path) > MAX_PATH_CHARS or "\x00" in path:
        raise ConfigError(
            f"--set {path[:60]!r}...: a field path of {len(path)} characters or with a NUL; "
            f"a field path has at most {MAX_PATH_CHARS} printable characters"
        )
    where = f"--set {path}"
    if len(value) > MAX_SET_CHARS:
        raise ConfigError(
            f"a value of {len(value):,} characters; a --set value may have at most "
            f"{MAX_SET_CHARS:,}",
            file=where,
            hint="put large values in the study file",
        )
    check_yaml_structure(value, where)
    try:
        parsed = yaml.load(value, Loader=StrictLoader) if value.strip() else ""
    except YamlRefused as exc:
        raise refused(exc, where) from None
    except yaml.YAMLError:
        parsed = value  # not YAML: the text itself (a description with ': ' in it)
    except (ValueError, OverflowError, RecursionError, TypeError) as exc:
        raise ConfigError(f"invalid value: {str(exc)[:100]}", file=where) from None
    if isinstance(parsed, str) and _NUMBER.fullmatch(parsed.strip()):
        parsed = float(parsed)  # YAML 1.1 reads 1e-3 (no dot) as a string
    check_finite(parsed, "--set", path)
    return path, parsed


#: ASCII digits only: Python's float() also reads other scripts' digits ("١٥e2" is 1500)
_NUMBER = re.compile(r"[-+]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][-+]?[0-9]+)")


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
                raise ConfigError(f"field path {_shown(path)!r}: missing '.' before {key[:60]!r}")
            parts.append(key)
            expect_key = False
        elif idx is not None:
            if not parts:
                raise ConfigError(f"field path {_shown(path)!r}: starts with a list index")
            parts.append(int(idx))
        else:
            if expect_key:
                raise ConfigError(f"field path {_shown(path)!r}: empty part")
            expect_key = True
    if pos != len(path) or expect_key or not parts:
        raise ConfigError(
            f"field path {_shown(path)!r}: expected names joined by '.', list items as [i]"
        )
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
                raise ConfigError(f"field path {_shown(path)!r}: no list item [{key}] there")
            node = node[key]
            continue
        if not isinstance(node, dict):
            raise ConfigError(
                f"field path {_shown(path)!r}: {key[:60]!r} is inside a value that is not a mapping"
            )
        if key not in node or node[key] is None:
            node[key] = [] if isinstance(nxt, int) else {}
        node = node[key]
    last = parts[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or not (-len(node) <= last < len(node)):
            raise ConfigError(f"field path {_shown(path)!r}: no list item [{last}] there")
        node[last] = value
    else:
        if not isinstance(node, dict):
            raise ConfigError(
                f"field path {_shown(path)!r}: the parent of {str(last)[:60]!r} is not a mapping"
            )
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
        path = _shown(format_loc(tuple(err["loc"]), data))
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
    if isinstance(inp, list) and typ not in {"value_error", "assertion_error"}:
        # a validator's own message already says what is wrong with the list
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
    study can add only its ``sweep`` to a base case. A relative cycle file the extended study
    names (``cycle.file``, ``cycles[i].file``, and the same paths in its sweep) is relative to
    that study's folder: it is made absolute (``rebase_files``), so a same-named file next to
    this one is never read in its place.
    """
    data = read_yaml_mapping(path)
    if "extends" not in data:
        return data
    parent = data.pop("extends")
    file = str(path)
    if not isinstance(parent, str) or not parent:
        raise ConfigError("expected the path of a study file", file=file, path="extends")
    if len(parent) > MAX_PATH_CHARS:
        raise ConfigError(
            f"a path of {len(parent)} characters; a path may have at most {MAX_PATH_CHARS}",
            file=file,
            path="extends",
        )
    shown = parent[:200]
    try:
        here = Path(path).resolve()
        target = (here.parent / parent).resolve()
        found, regular = target.exists(), target.is_file()
    except (OSError, RuntimeError, ValueError) as exc:
        # a symlink loop (RuntimeError before Python 3.13, OSError after), a name too long
        why = getattr(exc, "strerror", None) or str(exc)[:80]
        raise ConfigError(
            f"extended study {shown!r} cannot be read ({why})", file=file, path="extends"
        ) from None
    if target in _chain + (here,):
        raise ConfigError(f"extends {shown!r} makes a cycle", file=file, path="extends")
    if len(_chain) >= MAX_EXTENDS:
        raise ConfigError(
            f"more than {MAX_EXTENDS} studies extend each other", file=file, path="extends"
        )
    if not found:
        raise ConfigError(
            f"extended study {shown!r} not found (looked at {str(target)[:200]})",
            file=file,
            path="extends",
        )
    if not regular:
        raise ConfigError(
            f"extended study {shown!r} is not a regular file (a folder, device or pipe)",
            file=file,
            path="extends",
        )
    try:
        base = read_study_mapping(target, _chain + (here,))
    except ConfigError as exc:
        # the parent's own error, and which file extends it: "/etc/passwd: the top level is a
        # string" alone does not say where /etc/passwd came from
        if exc.file is None or exc.file == file or "(extended by " in exc.file:
            raise
        raise ConfigError(
            exc.detail,
            file=f"{exc.file} (extended by {file})",
            path=exc.path,
            hint=exc.hint,
        ) from None
    rebase_files(base, target.parent)
    return deep_merge(base, data)


def _moved(file: Any, from_dir: Path) -> Any:
    """``file``, a path relative to ``from_dir``, as an absolute path; anything else unchanged.

    Absolute, not relative to the extending file: the extending file may lie where no relative
    path reaches (another drive), and what it reads is then plain in the resolved study.
    """
    if not isinstance(file, str) or not file or "\x00" in file or Path(file).is_absolute():
        return file
    return os.path.normpath(from_dir / file)


def _rebase_at(parts: list[str | int], value: Any, move: Any) -> Any:
    """``value`` as written at field path ``parts`` with the cycle files in it moved by ``move``:
    ``cycle.file``, ``cycles[i].file`` and the mappings and lists holding them."""
    head, rest = (parts[0], parts[1:]) if parts else (None, [])
    if head == "cycle":
        if rest == ["file"]:
            return move(value)
        if not rest and isinstance(value, dict) and "file" in value:
            return {**value, "file": move(value["file"])}
    elif head == "cycles":
        if not rest and isinstance(value, list):
            return [_rebase_at(["cycle"], c, move) for c in value]
        if len(rest) == 1 and isinstance(rest[0], int):
            return _rebase_at(["cycle"], value, move)
        if len(rest) == 2 and isinstance(rest[0], int) and rest[1] == "file":
            return move(value)
    return value


def rebase_files(data: dict[str, Any], from_dir: Path) -> None:
    """In place: the relative cycle files of a study read from ``from_dir`` made absolute:
    ``cycle.file``, ``cycles[i].file`` and those paths set by its sweep's scenarios and grid
    values."""

    def move(file: Any) -> Any:
        return _moved(file, from_dir)

    for key in ("cycle", "cycles"):
        if key in data:
            data[key] = _rebase_at([key], data[key], move)
    sweeps = data.get("sweep")
    for sweep in sweeps if isinstance(sweeps, list) else [sweeps]:
        if not isinstance(sweep, dict):
            continue
        grid = sweep.get("grid")
        scenarios = sweep.get("scenarios")
        overrides = [grid] if isinstance(grid, dict) else []
        if isinstance(scenarios, dict):
            overrides += [o for o in scenarios.values() if isinstance(o, dict)]
        for over in overrides:
            for field_path, value in list(over.items()):
                try:
                    parts = split_path(str(field_path))
                except ConfigError:
                    continue  # the sweep's own check names it
                if over is grid and isinstance(value, list):
                    over[field_path] = [_rebase_at(parts, v, move) for v in value]
                elif over is not grid:
                    over[field_path] = _rebase_at(parts, value, move)


def load_study_data(path: str | Path, overrides: list[str] | None = None) -> dict[str, Any]:
    """The study file as a plain dict with ``extends`` and ``--set`` overrides applied (not yet
    validated)."""
    data = read_study_mapping(path)
    for text in overrides or []:
        # an override's error names the study it overrides as well as the --set it came from
        try:
            key, value = parse_override(text)
        except ConfigError as exc:
            file = f"{path}, {exc.file}" if exc.file else str(path)
            raise ConfigError(exc.detail, file=file, path=exc.path, hint=exc.hint) from None
        try:
            data = set_path(data, key, value)
        except ConfigError as exc:
            raise ConfigError(
                exc.detail, file=f"{path}, --set {_shown(key)}", hint=exc.hint
            ) from None
    return data


def load_study(path: str | Path, overrides: list[str] | None = None) -> Study:
    """Read, override and validate a study file. Raises ConfigError naming file and field path."""
    data = load_study_data(path, overrides)
    return build_study(data, file=str(path), base_dir=Path(path).resolve().parent)
