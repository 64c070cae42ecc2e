"""``ros2 run tog_sim describe``: print the robot's joints and the grasp objects.

A ROS-free command: it reads the same constants and object models the simulator uses.
Exit code 0, or 2 on bad arguments (e.g. an unknown object, with the valid names).
"""

from __future__ import annotations

import argparse
import json
import sys

from tog_sim.constants import ALL_JOINTS, ARM_JOINT_NAMES, FINGER_JOINT_NAMES, WRIST_JOINT_NAMES
from tog_sim.objects import OBJECT_NAMES, get_object


def joint_rows() -> list[dict]:
    """One dict per joint: name, group, limits (rad)."""
    group = {**{n: "arm" for n in ARM_JOINT_NAMES}, **{n: "wrist" for n in WRIST_JOINT_NAMES},
             **{n: "finger" for n in FINGER_JOINT_NAMES}}
    return [
        {"name": j.name, "group": group[j.name], "lower_rad": j.lower_rad, "upper_rad": j.upper_rad}
        for j in ALL_JOINTS
    ]


def object_rows(names: list[str]) -> list[dict]:
    """One dict per object: mass, parts, rest height, placeholder targets (object frame, m)."""
    rows = []
    for name in names:
        obj = get_object(name)
        rows.append({
            "name": obj.name,
            "mass_kg": round(obj.mass_kg, 4),
            "parts": list(obj.parts),
            "rest_height_m": round(obj.rest_height_m, 4),
            "placeholder_targets": {k: list(v) for k, v in obj.placeholder_targets.items()},
        })
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ros2 run tog_sim describe", description=__doc__.splitlines()[0])
    parser.add_argument("--object", action="append", help=f"only these objects ({', '.join(OBJECT_NAMES)})")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of tables")
    args = parser.parse_args(argv)
    names = args.object or list(OBJECT_NAMES)
    try:
        objects = object_rows(names)
    except ValueError as exc:
        parser.print_usage(sys.stderr)
        print(f"describe: error: {exc}", file=sys.stderr)
        return 2
    joints = joint_rows()
    if args.json:
        print(json.dumps({"joints": joints, "objects": objects}))
        return 0
    print(f"{len(joints)} joints ({len(ARM_JOINT_NAMES)} arm, {len(WRIST_JOINT_NAMES)} wrist, "
          f"{len(FINGER_JOINT_NAMES)} finger):")
    for j in joints:
        lim = "continuous" if j["lower_rad"] is None else f"{j['lower_rad']:+.4f} .. {j['upper_rad']:+.4f} rad"
        print(f"  {j['name']:<24} {j['group']:<7} {lim}")
    print(f"{len(objects)} objects:")
    for o in objects:
        targets = "; ".join(f"{k} {v}" for k, v in o["placeholder_targets"].items())
        print(f"  {o['name']:<11} {o['mass_kg']:.3f} kg  parts {'/'.join(o['parts'])}  "
              f"rests at {o['rest_height_m']:.3f} m  placeholder targets: {targets}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
