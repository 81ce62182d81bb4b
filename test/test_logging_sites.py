"""No rclpy logging call site changes its severity or its filters (issue 27).

rclpy identifies a logging call by its site (file, line, bytecode offset) and raises
``ValueError: Logger severity cannot be changed between calls`` when the same site logs with
another severity, or with other filter settings (``throttle_duration_sec``), later. jtp died of
``(log.warning if engage else log.info)(...)`` when the e-stop was released. The check reads
every module's AST: a logger (anything ``get_logger()`` returned) may only be called as
``logger.<level>(...)`` with a constant throttle, never through a chosen method, a variable
holding one of its methods, or ``logger.log(msg, <severity that varies>)``.
"""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
LEVELS = {"debug", "info", "warning", "warn", "error", "fatal"}
SKIP = {".venv", "build", "install", "log", "test"}


def _is_logger(node: ast.AST, names: set[str]) -> bool:
    """``<x>.get_logger()``, ``rclpy.logging.get_logger(..)`` or a name bound to one."""
    if isinstance(node, ast.Call):
        f = node.func
        return (
            isinstance(f, ast.Attribute | ast.Name)
            and getattr(f, "attr", getattr(f, "id", "")) == "get_logger"
        )
    return isinstance(node, ast.Name) and node.id in names


def _constant(node: ast.AST) -> bool:
    """A literal, or a module-level CONSTANT."""
    return isinstance(node, ast.Constant) or (isinstance(node, ast.Name) and node.id.isupper())


def violations(source: str, where: str) -> list[str]:
    tree = ast.parse(source)
    logger_names = {
        t.id
        for n in ast.walk(tree)
        if isinstance(n, ast.Assign) and _is_logger(n.value, set())
        for t in n.targets
        if isinstance(t, ast.Name)
    }
    called = {id(n.func) for n in ast.walk(tree) if isinstance(n, ast.Call)}
    bad = []
    for n in ast.walk(tree):
        if isinstance(n, ast.Attribute) and n.attr in LEVELS and _is_logger(n.value, logger_names):
            if id(n) not in called:
                bad.append(f"{where}:{n.lineno}: {ast.unparse(n)} chosen, not called in place")
        if not isinstance(n, ast.Call) or not isinstance(n.func, ast.Attribute):
            continue
        f = n.func
        if not _is_logger(f.value, logger_names):
            continue
        if f.attr == "log" and len(n.args) > 1 and not _constant(n.args[1]):
            bad.append(f"{where}:{n.lineno}: log() with a severity that varies")
        for kw in n.keywords:
            if kw.arg in ("throttle_duration_sec", "skip_first", "once") and not _constant(
                kw.value
            ):
                bad.append(f"{where}:{n.lineno}: {kw.arg}={ast.unparse(kw.value)} varies")
    return bad


def test_the_check_finds_the_estop_release_bug_and_its_cousins():
    jtp_before = "(self.get_logger().warning if engage else self.get_logger().info)('x')\n"
    assert violations(jtp_before, "jtp_node.py")
    alias = "log = self.get_logger()\nsay = log.warning if bad else log.info\nsay('x')\n"
    assert violations(alias, "a.py")
    assert violations("self.get_logger().info('x', throttle_duration_sec=t)\n", "b.py")
    assert violations("self.get_logger().log('x', level)\n", "c.py")
    fine = (
        "log = self.get_logger()\nif engage:\n    log.warning('x')\nelse:\n    log.info('x')\n"
        "log.info('y', throttle_duration_sec=2.0)\nlog.error('z', throttle_duration_sec=LOG_S)\n"
        "frame.info\ncv2.error\n"
    )
    assert violations(fine, "d.py") == []


def test_no_logging_call_site_in_the_tree_changes_its_severity():
    bad = []
    for path in sorted(REPO.rglob("*.py")):
        rel = path.relative_to(REPO)
        if rel.parts[0] in SKIP:
            continue
        bad += violations(path.read_text(encoding="utf-8"), str(rel))
    assert not bad, "\n".join(bad)
