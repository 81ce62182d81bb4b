"""Every results file and summary line says which machine made it (issue 28, item 4)."""

from __future__ import annotations

import json
import subprocess
import sys

from quadruped_grasp.machine import calibrate, machine_info, machine_line
from quadruped_grasp.results import write_results


def test_machine_info_names_the_cpu_cores_load_commit_and_a_calibration():
    m = machine_info()
    assert m["cpu_model"] and m["cores"] >= 1 and 1 <= m["usable_cores"] <= m["cores"]
    assert len(m["load_average"]) == 3
    c = m["calibration"]
    assert c["python_ops_per_s"] > 1e5 and c["numpy_ops_per_s"] > 1e3
    assert c["speed_index"] > 0.0
    assert m["commit"] is None or len(m["commit"].split("+")[0]) == 12
    line = machine_line(m)
    assert m["cpu_model"] in line and "speed index" in line and "load" in line


def test_the_calibration_counts_operations_per_second():
    c = calibrate(0.1)
    assert c["seconds"] == 0.1 and c["python_ops_per_s"] > c["numpy_ops_per_s"] > 0


def test_results_files_carry_the_machine(tmp_path, capsys):
    out = write_results({"figure": 1.5}, tmp_path / "r.json")
    written = json.loads((tmp_path / "r.json").read_text())
    assert written == out and written["figure"] == 1.5 and "calibration" in written["machine"]
    assert (
        json.loads(capsys.readouterr().out)["machine"]["cpu_model"]
        == written["machine"]["cpu_model"]
    )
    kept = write_results({"machine": {"cpu_model": "elsewhere"}}, None, show=None)
    assert kept["machine"] == {"cpu_model": "elsewhere"}  # a result from another machine


def test_the_summary_line_says_where_the_results_went(tmp_path, capsys):
    write_results({"figure": 2}, tmp_path / "r.json", show=None, summary_line=True)
    line = capsys.readouterr().out.strip()
    assert line.startswith(f"wrote {tmp_path / 'r.json'}; machine: ") and "speed index" in line
    write_results({"figure": 2}, None, show=lambda r: {"figure": r["figure"]}, summary_line=True)
    printed, line = capsys.readouterr().out.rstrip("\n").rsplit("\n", 1)
    assert json.loads(printed) == {"figure": 2} and line.startswith("machine: ")


def test_a_benchmark_cli_writes_its_machine(tmp_path):
    path = tmp_path / "timing.json"
    timing = ["timing", "--plans", "2", "--waypoints", "3", "--json", str(path)]
    proc = subprocess.run(
        [sys.executable, "-m", "grasp_eval.jtp_bench", *timing],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    data = json.loads(path.read_text())
    assert data["machine"]["usable_cores"] >= 1 and data["machine"]["calibration"]["seconds"] > 0
