"""README figures tied to the results files that made them.

A figure in README.md (or a doc) is preceded by a marker that names its source::

    <!-- fig results/realtime.json realtime.drive_squeezed.real_time_factor = 0.91 -->

``check`` reads every marker, looks the dotted key up in the JSON (integers index lists), and
compares the value at the precision the marker writes (0.91: two decimals; 20: an integer; a
string: equal). A results file rewritten by a new bench run then turns a stale README figure into
a failing test (test/test_readme_figures.py) until the text is updated. ``python -m
grasp_eval.readme_figures`` prints each marker with the value its file holds now.

Every results file a marker names must also say which machine made it (``machine``, written by
``quadruped_grasp.results.write_results``), so the README can give the machine beside the figure.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MARKER = re.compile(r"<!--\s*fig\s+(?P<file>\S+\.json)\s+(?P<key>\S+)\s*=\s*(?P<value>.+?)\s*-->")


@dataclass(frozen=True)
class Figure:
    document: str
    line: int
    file: str
    key: str
    text: str  # the value as the marker writes it


def figures(document: Path) -> list[Figure]:
    out = []
    for number, line in enumerate(document.read_text().splitlines(), 1):
        for m in MARKER.finditer(line):
            out.append(Figure(document.name, number, m["file"], m["key"], m["value"]))
    return out


def lookup(data, key: str):
    """``a.b.0.c``: dict keys and list indices; a KeyError names the part that is missing."""
    value = data
    for part in key.split("."):
        if isinstance(value, list):
            value = value[int(part)]
        elif isinstance(value, dict) and part in value:
            value = value[part]
        else:
            raise KeyError(f"{key}: no '{part}'")
    return value


def decimals(text: str) -> int | None:
    """Digits after the point the marker writes (None: not a number)."""
    try:
        float(text)
    except ValueError:
        return None
    return len(text.split(".", 1)[1]) if "." in text else 0


def matches(value, text: str) -> bool:
    places = decimals(text)
    if places is None or isinstance(value, str):
        return str(value) == text
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return str(value) == text
    # Rounded half away from zero at the marker's precision, with a little slack for the
    # binary representation (0.125 written as 0.13 or 0.12 both pass)
    return abs(float(value) - float(text)) <= 0.5 * 10.0**-places + 1e-9


def check(document: Path, root: Path = ROOT) -> list[str]:
    """Problems with the document's markers (empty: every figure matches its file)."""
    problems, machine_checked = [], set()
    for fig in figures(document):
        where = f"{fig.document}:{fig.line}"
        path = root / fig.file
        if not path.is_file():
            problems.append(f"{where}: {fig.file} does not exist")
            continue
        data = json.loads(path.read_text())
        if fig.file not in machine_checked:
            machine_checked.add(fig.file)
            if not isinstance(data, dict) or "machine" not in data:
                problems.append(f"{where}: {fig.file} does not say which machine made it")
        try:
            value = lookup(data, fig.key)
        except (KeyError, IndexError, ValueError) as e:
            problems.append(f"{where}: {fig.file}: {e}")
            continue
        if not matches(value, fig.text):
            problems.append(f"{where}: {fig.file} {fig.key} is {value!r}, the text says {fig.text}")
    return problems


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("documents", nargs="*", type=Path, default=[ROOT / "README.md"])
    args = parser.parse_args(argv)
    bad = 0
    for document in args.documents:
        for fig in figures(document):
            try:
                value = lookup(json.loads((ROOT / fig.file).read_text()), fig.key)
            except (OSError, KeyError, IndexError, ValueError) as e:
                value = f"<{e}>"
            ok = matches(value, fig.text)
            bad += not ok
            print(
                f"{'ok ' if ok else 'OLD'} {fig.document}:{fig.line} {fig.file} {fig.key} "
                f"text {fig.text} file {value}"
            )
        for problem in check(document):
            if "machine" in problem:
                print(problem)
                bad += 1
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
