#!/usr/bin/env bash
# Idempotent set-up: a virtual environment in .venv with mm_arm installed (editable).
# A system ROS 2 install (rclpy importable, e.g. after sourcing /opt/ros/<distro>/setup.bash) is
# used as it is; only where `import rclpy` fails are the ROS 2 wheels installed into the venv.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
VENV=.venv
stamp="$VENV/.mm_arm_setup"
inputs_hash=$(cat setup.py pyproject.toml scripts/setup_env.sh | sha1sum | cut -d' ' -f1)

if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$inputs_hash" ] && "$VENV/bin/python" -c "import rclpy" 2>/dev/null; then
  exit 0
fi

if [ ! -x "$VENV/bin/python" ]; then
  if "$PY" -c "import rclpy" 2>/dev/null; then
    echo "[setup] system rclpy found: venv with system site packages"
    "$PY" -m venv --system-site-packages "$VENV"
  else
    "$PY" -m venv "$VENV"
  fi
fi
"$VENV/bin/python" -m pip install -q --upgrade pip 2>/dev/null || true
# ray: the sweep engine's optional backend; viz: the Foxglove server (mm_arm view): installed here
# so their tests run (and CI) too
extras="test,ray,viz"
if ! "$VENV/bin/python" -c "import rclpy" 2>/dev/null; then
  echo "[setup] no rclpy: installing the ROS 2 wheels into $VENV"
  extras="test,ray,viz,ros-wheels"
fi
"$VENV/bin/python" -m pip install -q -e ".[$extras]"
"$VENV/bin/python" -c "import rclpy, sensor_msgs.msg, std_msgs.msg"
echo "$inputs_hash" > "$stamp"
echo "[setup] ready: $VENV"
