#!/usr/bin/env bash
# The paper's dense PCCL protocol (3000 epochs, Table I) end to end, once in process and
# once through ROS (sim_node + curriculum_node + agent over DDS), one after the other so
# neither run's wall time is shared with the other. Resumable: rerun it and each run
# continues from its last checkpoint; a finished run is skipped.
#   usage: benchmarks/run_paper_protocol.sh [SEED]   (results under runs/paper-*)
set -uo pipefail
cd "$(dirname "$0")/.."
seed="${1:-0}"
py=.venv/bin/python
# Domain 7 by default: the tests use 20-99 (tests/conftest.py), a shared domain cross-talks.
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-7}"
for transport in inproc ros; do
  dir="runs/paper-dense-pccl-${transport}-s${seed}"
  if [ -f "$dir/summary.json" ]; then echo "$dir done"; continue; fi
  if [ -f "$dir/checkpoint.pt" ]; then
    $py -m pccl_agent.apps.train --resume "$dir" --no-progress >> "$dir.out" 2>&1
  else
    mkdir -p runs
    $py -m pccl_agent.apps.train --transport "$transport" --seed "$seed" --run-dir "$dir" \
      --no-progress > "$dir.out" 2>&1
  fi
  echo "$dir exit $?"
done
