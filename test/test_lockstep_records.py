"""scripts/dev/lockstep_records.py compares two sets of records field by field."""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location(
    "lockstep_records", REPO / "scripts" / "dev" / "lockstep_records.py"
)
records = importlib.util.module_from_spec(spec)
spec.loader.exec_module(records)


def test_records_compare_exactly_except_the_wall_clock(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir(), b.mkdir()
    base = {"sim_time_s": 8.0, "odometry_error_m": math.nan, "trace": {"t": [0.0, 0.005]}}
    for d, wall, odo in ((a, 12.0, 0.0035), (b, 30.0, 0.0035)):
        (d / "static_100.json").write_text(json.dumps({**base, "wall_time_s": wall}))
        (d / "dts_100.json").write_text(json.dumps({**base, "odometry_error_m": odo}))
    (b / "dts_100.json").write_text(json.dumps({**base, "odometry_error_m": 0.00342}))
    lines = records.compare(a, b)
    assert lines == ["dts_100: DIFFER ['odometry_error_m']", "static_100: identical"]
    assert records.main(["compare", str(a), str(a)]) == 0
    assert records.main(["compare", str(a), str(b)]) == 1
