"""What a larger HRI stack does with tog: each object grasped to use it, then to hand it over,
on the object poses a perception node reports.

Bring up the graph, the stand-in perception node and a policy that serves the Grasp action on
that node's poses first:
    ros2 run tog_bringup bringup &
    ros2 run tog_sim perceive &
    ros2 run tog_policy grasp --serve --intention use --object-source perceive --ros-args -r /objects:=/perception/objects &
    python examples/hri_pick_and_handover.py

``perceive`` reads the sim's true poses on ``/objects`` and publishes them as a camera pipeline
would (noise, bias, latency, dropouts) on ``/perception/objects``; the remap points the policy's
``/objects`` there, and ``--object-source perceive`` binds it to that node alone. A stack with a
perception of its own remaps the policy to that node's topic instead.

Prints one line per goal and a summary; exit code 0 when all six grasps succeeded.
"""

import sys

from tog_policy.client import GraspClient

GOALS = [(object_name, intent) for object_name in ("hammer", "flashlight", "light_bulb")
         for intent in ("use", "handoff")]


def main() -> int:
    succeeded = 0
    with GraspClient() as robot:
        for object_name, intent in GOALS:
            result = robot.grasp(object_name, intent)
            succeeded += result.success
            print(f"{object_name} to {intent}: {'success' if result.success else 'failed'}; "
                  f"lift {result.lift_height_m:.3f} m, grasp point {result.distance_to_intent_target_m:.3f} m "
                  f"from the {intent} target ({result.distance_to_other_target_m:.3f} m from the other); "
                  f"{result.message}", flush=True)
    print(f"{succeeded} of {len(GOALS)} grasps succeeded", flush=True)
    return 0 if succeeded == len(GOALS) else 1


if __name__ == "__main__":
    sys.exit(main())
