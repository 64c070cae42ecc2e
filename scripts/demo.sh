#!/usr/bin/env bash
# The main job, run by `make demo` inside the sourced environment (scripts/env.sh):
# bring the graph up, grasp the hammer to hand it over (one episode, recorded to an MCAP bag),
# show the bag as both bag libraries read it, shut down cleanly. It says what it runs.
set -euo pipefail
cd "$(dirname "$0")/.."
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( (RANDOM % 100) + 1 ))}"
BAGS="${TOG_DEMO_BAGS:-bags/demo}"
mkdir -p "$BAGS"

echo "== tog demo (ROS_DOMAIN_ID=$ROS_DOMAIN_ID, DDS on localhost) =="
echo "-- 1. ros2 run tog_bringup bringup: sim (lockstep), osc, synergy decoder, one process each"
ros2 run tog_bringup bringup > "$BAGS/bringup.log" 2>&1 &
bringup=$!
cleanup() { kill -INT "$bringup" 2>/dev/null && wait "$bringup" 2>/dev/null || true; }
trap cleanup EXIT

policy=()
if [ -d ros2_ws/src/tog_policy/tog_policy/policies/default ]; then
  echo "-- 2. ros2 run tog_policy grasp --intention handoff --object hammer --record $BAGS (shipped policy)"
else
  echo "-- 2. ros2 run tog_policy grasp --intention handoff --object hammer --scripted --record $BAGS"
  echo "      (no shipped policy in this checkout yet: the scripted grasp stands in, not a learned policy)"
  policy=(--scripted)
fi
set +e
ros2 run tog_policy grasp --intention handoff --object hammer "${policy[@]}" --record "$BAGS" | tee "$BAGS/grasp.out"
status=${PIPESTATUS[0]}
set -e
bag=$(python -c "import json,sys; print(json.loads(open(sys.argv[1]).read().strip().splitlines()[-1])['results'][0]['bag_path'])" "$BAGS/grasp.out")
echo "-- 3. the episode's bag: $bag"
python - "$bag" <<'PY'
import sys
from tog_sim import bags
bag = sys.argv[1]
rb, mc = bags.read_rosbags(bag, decode=False), bags.read_mcap(bag, decode=False)
print(f"{'topic':<22} {'rosbags':>8} {'mcap':>6}")
for topic in sorted(set(rb.counts) | set(mc.counts)):
    print(f"{topic:<22} {rb.counts.get(topic, 0):>8} {mc.counts.get(topic, 0):>6}")
print("metadata:", {k: mc.custom[k] for k in ("object", "intent", "seed", "success") if k in mc.custom})
PY
echo "-- 4. ros2 run tog_sim replay $bag"
ros2 run tog_sim replay "$bag"
echo "-- 5. shutting the graph down"
cleanup
trap - EXIT
echo "demo finished: grasp exit code $status (0 = the episode succeeded)"
