#!/usr/bin/env bash
# Build the interface packages of interfaces/ (tf2_msgs, control_msgs, vision_msgs: upstream's
# Jazzy definitions, not on PyPI) into a venv whose ROS 2 comes from PyPI wheels (issue 32).
#
#   scripts/build_interfaces.sh [--force] [VENV]     (VENV: default .venv of this checkout)
#
# - A package already importable from somewhere else (a real ROS install on PYTHONPATH, or a
#   wheel) is used as it is: nothing is built for it, and a copy this script installed earlier
#   is removed so that it cannot shadow the real one.
# - Installs nothing from the network: the build tools (rosidl generators, ament_cmake,
#   colcon) are wheels of requirements.lock; cmake and a C/C++ compiler come from the system.
# - The wheels' *Export.cmake files name the Python and numpy include folders of the machine
#   they were built on; those entries are re-pointed to this venv's (only files in VENV/share,
#   only entries that do not exist; a second run changes nothing).
# - colcon installs into the venv's own prefix, as the ROS wheels are laid out: Python packages
#   in VENV/lib/pythonX.Y/site-packages, libraries in VENV/lib (on the library path that
#   ros_wheels_bootstrapper.pth sets for every VENV/bin/python), share/ and the ament index in
#   VENV/share. Nothing needs sourcing.
# - Skipped at once when a stamp says the same sources were built against the same wheels.
set -euo pipefail

FORCE=0
if [[ "${1:-}" == "--force" ]]; then
  FORCE=1
  shift
fi
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$(cd "${1:-$REPO/.venv}" && pwd)"
PY="$VENV/bin/python"
SRC="$REPO/interfaces"
PACKAGES=(tf2_msgs control_msgs vision_msgs)
RECORDS="$VENV/share/quadruped_grasp_interfaces"  # what this script installed, per package
BUILD="$VENV/build-interfaces"                   # colcon's build and log folders

[[ -x "$PY" ]] || { echo "build_interfaces: no python in $VENV" >&2; exit 1; }

# Which packages need building: those not importable, or importable only from our own copy.
# (From /, with the caller's PYTHONPATH: a sourced ROS install is found there.)
mapfile -t STATES < <(cd / && "$PY" - "$RECORDS" "${PACKAGES[@]}" <<'EOF'
import importlib.util
import os
import sys

records, packages = sys.argv[1], sys.argv[2:]
for pkg in packages:
    spec = importlib.util.find_spec(pkg)
    where = list(spec.submodule_search_locations or [spec.origin]) if spec else []
    record = os.path.join(records, pkg + ".manifest")
    ours = os.path.isfile(record) and all(
        os.path.realpath(os.path.join(w, "__init__.py")) in open(record).read().split()
        for w in where
    )
    print(pkg, "missing" if spec is None else "ours" if ours else "external", *where)
EOF
)

uninstall() {  # remove the files this script installed for package $1
  local record="$RECORDS/$1.manifest"
  [[ -f "$record" ]] || return 0
  echo "build_interfaces: removing the copy of $1 built here"
  while IFS= read -r f; do
    [[ "$f" == "$VENV"/* ]] && rm -f "$f"
  done <"$record"
  rm -f "$record"
  # and what colcon wrote beside CMake's install (environment hooks, its package index)
  rm -rf "$VENV"/lib/python3*/site-packages/"$1" "$VENV"/lib/python3*/site-packages/"$1"-*.egg-info \
    "$VENV/share/$1" "$VENV/include/$1" \
    "$VENV/share/colcon-core/packages/$1"
}

TODO=()
for state in "${STATES[@]}"; do
  read -r pkg how where <<<"$state"
  if [[ "$how" == external ]]; then
    echo "build_interfaces: $pkg is installed ($where): using it, building nothing for it"
    uninstall "$pkg"
  else
    TODO+=("$pkg")
  fi
done
if [[ ${#TODO[@]} -eq 0 ]]; then
  rm -f "$VENV"/.interfaces-*
  exit 0
fi

# The stamp: these sources, this script, the packages to build, the ROS wheels' versions.
KEY="$( (cd "$REPO" && find interfaces -mindepth 2 -type f -print0 | sort -z | xargs -0 sha1sum) \
  | cat - "${BASH_SOURCE[0]}" <(echo "${TODO[*]}") \
  <(ls "$VENV"/lib/python3*/site-packages | grep -E '^ros_.*\.dist-info$') | sha1sum | cut -c1-12)"
STAMP="$VENV/.interfaces-$KEY"
if [[ $FORCE == 0 && -f "$STAMP" ]]; then
  exit 0
fi

for tool in cmake c++ cc; do
  command -v "$tool" >/dev/null || { echo "build_interfaces: needs $tool (apt-get install cmake g++)" >&2; exit 1; }
done
[[ -x "$VENV/bin/colcon" ]] || { echo "build_interfaces: colcon missing: pip install -r requirements.lock" >&2; exit 1; }

# Re-point the wheels' exported include folders to this venv's Python and numpy.
"$PY" - "$VENV" <<'EOF'
import pathlib
import re
import sys
import sysconfig

import numpy

venv = pathlib.Path(sys.argv[1])
python_include, numpy_include = sysconfig.get_paths()["include"], numpy.get_include()


def local(path: str) -> str:
    if pathlib.Path(path).exists():
        return path
    if re.search(r"/include/python3\.\d+$", path):
        return python_include
    if re.search(r"/numpy/(_core|core)/include$", path):
        return numpy_include
    return path


def fix(match: re.Match) -> str:
    paths = match.group(2).split(";")
    return match.group(1) + ";".join(local(p) for p in paths) + '"'


patched = 0
for export in sorted(venv.glob("share/*/cmake/*Export.cmake")):
    text = export.read_text()
    new = re.sub(r'(INTERFACE_INCLUDE_DIRECTORIES ")([^"]*)"', fix, text)
    if new != text:
        export.write_text(new)
        patched += 1
if patched:
    print(f"build_interfaces: re-pointed the include folders of {patched} *Export.cmake files")
EOF

echo "build_interfaces: building ${TODO[*]} into $VENV (a minute or two)"
start=$SECONDS
mkdir -p "$BUILD" "$RECORDS"
# colcon and CMake find the wheels' packages in the venv prefix; the venv's python runs the
# generators and is the one the Python bindings are built for.
(
  cd "$BUILD"
  export PATH="$VENV/bin:$PATH" CMAKE_PREFIX_PATH="$VENV" AMENT_PREFIX_PATH="$VENV"
  unset PYTHONPATH
  "$VENV/bin/colcon" --log-base "$BUILD/log" build --base-paths "$SRC" \
    --packages-select "${TODO[@]}" --build-base "$BUILD/build" --install-base "$VENV" \
    --merge-install --parallel-workers 1 --event-handlers console_cohesion+ \
    --cmake-args -DBUILD_TESTING=OFF -DCMAKE_BUILD_TYPE=Release -DPython3_EXECUTABLE="$PY" \
    >"$BUILD/colcon.log" 2>&1
) || { tail -n 60 "$BUILD/colcon.log" >&2; echo "build_interfaces: failed, log: $BUILD/colcon.log" >&2; exit 1; }

for pkg in "${TODO[@]}"; do
  # CMake's list of what it installed, to tell our copy from a real install (and remove it)
  xargs -d '\n' realpath -m <"$BUILD/build/$pkg/install_manifest.txt" >"$RECORDS/$pkg.manifest"
done

# The built packages import and load their type support from the venv's python, unsourced.
(cd / && env -u PYTHONPATH "$PY" -c '
import sys
for pkg in sys.argv[1:]:
    __import__(pkg + ".msg")
from rclpy.type_support import check_for_type_support
import importlib
for name in sys.argv[1:]:
    module = importlib.import_module(name + ".msg")
    for attr in dir(module):
        if not attr.startswith("_"):
            check_for_type_support(getattr(module, attr))
' "${TODO[@]}") || { echo "build_interfaces: built, but does not import" >&2; exit 1; }

rm -f "$VENV"/.interfaces-*
touch "$STAMP"
echo "build_interfaces: built ${TODO[*]} in $((SECONDS - start)) s"
