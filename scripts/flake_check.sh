#!/usr/bin/env bash
# Run the fast suite RUNS times (default 5) with one competing busy process on the machine and
# report every failure. A flaky test fails CI at random; this finds it before CI does.
#   scripts/flake_check.sh [RUNS] [extra pytest args...]      (make flake-check RUNS=5)
set -u
cd "$(dirname "$0")/.."
runs="${1:-5}"
shift || true
py=.venv/bin/python
log_dir="${FLAKE_LOG_DIR:-/tmp/flake_check}"
mkdir -p "$log_dir"
export MUJOCO_GL="${MUJOCO_GL:-egl}" PYOPENGL_PLATFORM="${PYOPENGL_PLATFORM:-egl}"
"$py" -c "while True: pass" &   # the known load: one busy core
busy=$!
trap 'kill $busy 2>/dev/null' EXIT
failed_runs=0
for i in $(seq 1 "$runs"); do
  start=$(date +%s)
  "$py" -m pytest -m "not slow" -q -p no:cacheprovider "$@" > "$log_dir/run_$i.log" 2>&1
  rc=$?
  summary=$(tail -1 "$log_dir/run_$i.log")
  echo "run $i/$runs: rc=$rc in $(( $(date +%s) - start )) s: $summary"
  if [ "$rc" -ne 0 ]; then
    failed_runs=$((failed_runs + 1))
    grep -E "^(FAILED|ERROR) " "$log_dir/run_$i.log" | sed 's/^/    /'
  fi
done
echo "flake check: $failed_runs of $runs runs failed (logs: $log_dir), with one busy process"
[ "$failed_runs" -eq 0 ]
