#!/usr/bin/env bash
# Build the workspace with colcon in a throw-away venv and list the installed executables.
# colcon-core wants setuptools < 80, so it gets its own venv (GOTCHAS).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
venv="$(mktemp -d)/colcon-venv"
python3 -m venv "$venv"
"$venv/bin/pip" install --quiet colcon-common-extensions
work="$(mktemp -d)"
cp -rL "$root/ros2_ws/." "$work/"
cd "$work"
"$venv/bin/colcon" build 2>&1 | tail -3
for pkg in pccl_sim_bridge pccl_curriculum pccl_agent; do
  ls "install/$pkg/lib/$pkg/"
done
test -f install/pccl_sim_bridge/share/ament_index/resource_index/packages/pccl_sim_bridge
find install -name ur5e.urdf | grep -q . && echo "colcon build OK in $work"
