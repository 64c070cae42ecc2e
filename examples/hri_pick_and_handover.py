"""What a larger HRI stack does with tog: pick up the hammer to use it, then the light bulb to hand it over.

Run the graph and a serving policy first:
    ros2 run tog_bringup bringup &
    ros2 run tog_policy grasp --serve --intention use &        # add --scripted until a policy ships
    python examples/hri_pick_and_handover.py
Prints each result; exit code 0 when both grasps succeeded.
"""

import sys

from tog_policy.client import GraspClient


def main() -> int:
    tasks = [("hammer", "use"), ("light_bulb", "handoff")]
    ok = True
    with GraspClient() as robot:
        for object_name, intent in tasks:
            result = robot.grasp(object_name, intent)
            ok &= result.success
            print(f"{object_name} to {intent}: {'success' if result.success else 'failed'}; "
                  f"lift {result.lift_height_m:.3f} m, grasp point {result.distance_to_intent_target_m:.3f} m "
                  f"from the {intent} target ({result.distance_to_other_target_m:.3f} m from the other); "
                  f"{result.message}", flush=True)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
