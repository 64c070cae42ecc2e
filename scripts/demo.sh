#!/usr/bin/env bash
# The main job, run by `make demo` inside the sourced environment (scripts/env.sh).
# It says what it runs; nothing here pretends to be a step that does not exist yet.
set -euo pipefail
cd "$(dirname "$0")/.."
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( (RANDOM % 100) + 1 ))}"

echo "== tog demo =="
echo "-- 1. graph health: ros2 run tog_policy doctor (real rclpy node, tog_msgs over Fast DDS on localhost)"
ros2 run tog_policy doctor
echo "-- 2. robot and objects: ros2 run tog_sim describe"
ros2 run tog_sim describe
if python -c "import tog_sim.scripted" 2>/dev/null; then
  echo "-- 3. scripted grasp in MuJoCo (no learning): hammer, handoff point"
  python -m tog_sim.scripted --object hammer --intent handoff
else
  echo "-- 3. skipped: the simulation core (tog_sim.scripted) is not in this checkout yet"
fi
echo "-- not yet part of the demo: the node graph and the trained policy (issues 5 and 6)"
