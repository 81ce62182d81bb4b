"""Rewrite imports to the ROS-free core / ``quadruped_grasp.ros`` split (issue 30, item 7).

Usage::

    python scripts/dev/rewrite_imports.py [--check] PATH...

PATH is a file or a folder (searched for ``*.py`` and ``*.md``). Each file is rewritten in place;
``--check`` only lists the files that would change (exit 1 when any would). Running it again on
its own output changes nothing. Afterwards sort and format what changed::

    ruff check --select I --fix PATH... && ruff format PATH...

What it rewrites (the tables below are the whole mapping):

- ``from OLD import a, b`` (at any depth, lazy imports included): each name goes to the module
  it lives in now (``NAMES``, then ``MODULES``); one statement becomes one per new module when
  the names part ways;
- ``from quadruped_grasp import ros_entry`` (a moved module imported by name) becomes
  ``from quadruped_grasp.ros import entry as ros_entry``, so its uses stay as they are;
- every dotted mention, in code, strings (``monkeypatch`` targets) and prose: ``import OLD``,
  ``OLD.name``;
- ``<intrinsics>.to_camera_info()`` becomes ``camera_info_msg(<intrinsics>)`` (the method left
  the ROS-free ``PinholeIntrinsics``), with the import of ``camera_info_msg`` added.

Markdown files get the dotted mentions only. Comments inside a parenthesised import that is
split are dropped.
"""

from __future__ import annotations

import argparse
import ast
import re
import sys
from pathlib import Path

# Modules that moved whole (old -> new).
MODULES: dict[str, str] = {
    "quadruped_grasp.qos": "quadruped_grasp.ros.qos",
    "quadruped_grasp.ros_entry": "quadruped_grasp.ros.entry",
    "quadruped_grasp.ros_time": "quadruped_grasp.ros.stamps",
    "quadruped_grasp.image_conversion": "quadruped_grasp.ros.image_conversion",
    "quadruped_grasp.diagnostics": "quadruped_grasp.ros.diagnostics",
}
# Names that left a module that stays, or went elsewhere than its module ((old, name) -> new).
NAMES: dict[tuple[str, str], str] = {
    ("quadruped_grasp.diagnostics", "RollingStats"): "quadruped_grasp.rolling_stats",
    ("quadruped_grasp.params", "declare_config"): "quadruped_grasp.ros.params",
    ("quadruped_grasp.params", "descriptor"): "quadruped_grasp.ros.params",
    ("quadruped_grasp.params", "unknown_overrides"): "quadruped_grasp.ros.params",
    ("quadruped_grasp.params", "ROS_OWN_PARAMETERS"): "quadruped_grasp.ros.params",
    ("quadruped_grasp.robot_model", "standing_joint_positions"): "quadruped_grasp.standing",
    ("quadruped_grasp.robot_model", "standing_com_xy"): "quadruped_grasp.standing",
}
# A method that became a function of another module: obj.METHOD() -> FUNCTION(obj).
METHOD = "to_camera_info"
FUNCTION_MODULE, FUNCTION = "quadruped_grasp.ros.camera_info", "camera_info_msg"
CAMERA_MODULE = "quadruped_grasp.camera"  # the new import goes beside this one's

SUFFIXES = (".py", ".md")


def target_module(module: str, name: str) -> str:
    """Where ``name`` of ``module`` is imported from now."""
    return NAMES.get((module, name)) or MODULES.get(module, module)


def _alias(a: ast.alias) -> str:
    return a.name if a.asname is None else f"{a.name} as {a.asname}"


def _import_from(node: ast.ImportFrom) -> list[str] | None:
    """The statements replacing ``node``, or None when it stays as it is."""
    if node.level:
        return None
    module = node.module or ""
    groups: dict[str, list[str]] = {}
    for a in node.names:
        full = f"{module}.{a.name}"
        if full in MODULES:  # from quadruped_grasp import ros_entry
            parent, _, last = MODULES[full].rpartition(".")
            groups.setdefault(parent, []).append(f"{last} as {a.asname or a.name}")
        else:
            groups.setdefault(target_module(module, a.name), []).append(_alias(a))
    if list(groups) == [module]:
        return None
    return [f"from {m} import {', '.join(names)}" for m, names in groups.items()]


def _method_calls(tree: ast.AST) -> list[ast.Call]:
    return [
        n
        for n in ast.walk(tree)
        if isinstance(n, ast.Call)
        and isinstance(n.func, ast.Attribute)
        and n.func.attr == METHOD
        and not n.args
        and not n.keywords
    ]


def _has_function_import(tree: ast.Module) -> bool:
    return any(
        isinstance(n, ast.ImportFrom)
        and n.module == FUNCTION_MODULE
        and any(a.name == FUNCTION and a.asname is None for a in n.names)
        for n in ast.walk(tree)
    )


def rewrite_python(source: str) -> str:
    """``source`` with its import statements and method calls moved (see the module docstring)."""
    data = source.encode()
    line_starts = [0]
    for line in data.splitlines(keepends=True):
        line_starts.append(line_starts[-1] + len(line))

    def offset(line: int, col: int) -> int:  # ast columns count UTF-8 bytes
        return line_starts[line - 1] + col

    tree = ast.parse(source)
    edits: list[tuple[int, int, bytes]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            statements = _import_from(node)
            if statements is not None:
                indent = b" " * node.col_offset
                text = ("\n" + indent.decode()).join(statements).encode()
                start = offset(node.lineno, node.col_offset)
                edits.append((start, offset(node.end_lineno, node.end_col_offset), text))
    calls = _method_calls(tree)
    for call in calls:
        obj = call.func.value
        inner = data[
            offset(obj.lineno, obj.col_offset) : offset(obj.end_lineno, obj.end_col_offset)
        ]
        start, end = (
            offset(call.lineno, call.col_offset),
            offset(call.end_lineno, call.end_col_offset),
        )
        edits.append((start, end, FUNCTION.encode() + b"(" + inner + b")"))
    after = len(data) + 1  # where the edit after this one starts
    for start, end, text in sorted(edits, reverse=True):
        if end > after:
            raise ValueError("nested rewrites (a method call inside another): edit by hand")
        data, after = data[:start] + text + data[end:], start
    out = data.decode()
    if calls and not _has_function_import(tree):
        out = _add_import(out, f"from {FUNCTION_MODULE} import {FUNCTION}")
    return out


def _add_import(source: str, statement: str) -> str:
    """``statement`` after the last import of ``quadruped_grasp.camera`` (in whichever scope: a
    lazy one inside a function gets a lazy neighbour), else after the last import at the top."""
    tree = ast.parse(source)
    camera = [
        n for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module == CAMERA_MODULE
    ]
    if camera:
        anchor = max(camera, key=lambda n: n.end_lineno)
        last, indent = anchor.end_lineno, anchor.col_offset
    else:
        tops = [n.end_lineno for n in tree.body if isinstance(n, ast.Import | ast.ImportFrom)]
        last, indent = max(tops, default=0), 0
        if not tops and tree.body and isinstance(tree.body[0], ast.Expr):  # after the docstring
            last = tree.body[0].end_lineno
    lines = source.splitlines(keepends=True)
    lines.insert(last, " " * indent + statement + "\n")
    return "".join(lines)


def _dotted_patterns() -> list[tuple[re.Pattern[str], str]]:
    """old.dotted.name -> new.dotted.name (the names before the modules), and a moved module's
    file path in prose (quadruped_grasp/qos.py)."""
    patterns = [
        (re.compile(rf"(?<![\w.]){re.escape(f'{old}.{name}')}\b"), f"{new}.{name}")
        for (old, name), new in NAMES.items()
    ]
    for old, new in MODULES.items():
        patterns.append((re.compile(rf"(?<![\w.]){re.escape(old)}\b"), new))
        old_path, new_path = (m.replace(".", "/") + ".py" for m in (old, new))
        patterns.append((re.compile(rf"(?<![\w./]){re.escape(old_path)}"), new_path))
    return patterns


PATTERNS = _dotted_patterns()


def rewrite_dotted(text: str) -> str:
    for pattern, new in PATTERNS:
        text = pattern.sub(new, text)
    return text


def rewrite(text: str, suffix: str) -> str:
    if suffix == ".py":
        text = rewrite_python(text)
    return rewrite_dotted(text)


def files(paths: list[Path]) -> list[Path]:
    out: list[Path] = []
    for p in paths:
        if p.is_dir():
            out += sorted(
                f
                for f in p.rglob("*")
                if f.suffix in SUFFIXES and not any(part.startswith(".") for part in f.parts)
            )
        else:
            out.append(p)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("paths", nargs="+", type=Path)
    parser.add_argument(
        "--check", action="store_true", help="list what would change, write nothing"
    )
    args = parser.parse_args(argv)
    changed = []
    for path in files(args.paths):
        if path.resolve() == Path(__file__).resolve():  # its tables name the old modules
            continue
        text = path.read_text(encoding="utf-8")
        new = rewrite(text, path.suffix)
        if new != text:
            changed.append(path)
            if not args.check:
                path.write_text(new, encoding="utf-8")
    for path in changed:
        print(path)
    return 1 if args.check and changed else 0


if __name__ == "__main__":
    sys.exit(main())
