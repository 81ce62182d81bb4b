#!/usr/bin/env bash
# Issue 29's before/after on one machine: the graph of commit BEFORE (default 71d8de4, the
# issue's) and of this checkout, each run as `squeeze -n 1 grasp_scenario bench --mode realtime`
# (the whole command, recorder included, on one core beside a busy process: the old harness has
# no --squeeze), the issue's seeds (3 episodes each of static, dts, dbs, dtbs from seed 6200).
# Writes results/before_after_squeezed_{before,after}.json with this machine's description.
#   scripts/before_after_squeezed.sh [BEFORE_COMMIT]
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
BEFORE=${1:-71d8de4}
PY=$ROOT/.venv/bin/python
ARGS=(bench --mode realtime --scenarios static,dts,dbs,dtbs --episodes 3 --seed 6200)
WT=$(mktemp -d /tmp/quadruped_grasp_before.XXXXXX)
trap 'git worktree remove --force "$WT" >/dev/null 2>&1 || true' EXIT
git worktree add --detach "$WT" "$BEFORE" >/dev/null
# the squeeze is this checkout's; the command inside it runs the old tree
"$PY" -m grasp_eval.squeeze -n 1 bash -c 'cd "$1" && shift && PYTHONPATH="$PWD" exec "$@"' _ "$WT" \
   "$PY" -m grasp_eval.scenario_runner "${ARGS[@]}" --json "$ROOT/results/before_after_squeezed_before.json"
"$PY" -m grasp_eval.squeeze -n 1 "$PY" -m grasp_eval.scenario_runner "${ARGS[@]}" \
   --json results/before_after_squeezed_after.json
# the old harness does not describe its machine: add it (measured now, on this machine)
"$PY" - "$BEFORE" <<'PY'
import json, sys
from quadruped_grasp.machine import machine_info
p = "results/before_after_squeezed_before.json"
d = json.load(open(p))
info = machine_info()
info["commit"] = sys.argv[1]
d["machine"] = info
d["note"] = "run by scripts/before_after_squeezed.sh; machine measured after the run"
json.dump(d, open(p, "w"), indent=2)
PY
