#!/usr/bin/env bash
# The two commands for a fresh machine (only Python 3.11 and pip needed):
#   ./run.sh demo   set up .venv and run the main job
#   ./run.sh test   set up .venv and run the test suite
# plus: ./run.sh setup | lint | bench
set -euo pipefail
cd "$(dirname "$0")"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
# Each run picks its own DDS domain so parallel runs on one machine do not hear each other.
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-$(( ($$ % 100) + 1 ))}
PY=.venv/bin/python
cmd=${1:-demo}
shift || true
case "$cmd" in
  setup) bash scripts/setup_env.sh ;;
  demo)  bash scripts/setup_env.sh && exec .venv/bin/mm_arm run config/scenarios/pick_and_place.yaml "$@" ;;
  test)  bash scripts/setup_env.sh && exec "$PY" -m pytest -q test "$@" ;;
  lint)  bash scripts/setup_env.sh && .venv/bin/ruff check . && exec .venv/bin/ruff format --check . ;;
  bench) bash scripts/setup_env.sh && "$PY" bench/bench_plant.py "$@" && "$PY" bench/bench_graph.py && "$PY" bench/bench_recording.py && "$PY" bench/bench_recording.py --executor single && "$PY" bench/bench_sweep.py && exec "$PY" bench/bench_score.py ;;
  *) echo "usage: ./run.sh {demo|test|setup|lint|bench} [args]" >&2; exit 2 ;;
esac
