"""``ros2 run tog_sim replay BAG``: re-simulate a recorded episode and compare with the bag.

ROS-free: the bag is read with rosbags; the episode is reset from its recorded metadata
(object, intent, seed) and stepped, in lockstep, with the recorded ``/arm/effort_cmd`` and
``/hand/joint_targets`` of each state's stamp through ``GraphSimulation``, the code the sim
node runs. Prints the largest joint-position deviation from the recorded ``/joint_states``
as JSON (last line). On the same machine and MuJoCo build the replay is exact (0 rad);
``--tolerance`` sets the exit code's bound (exit 1 when exceeded, 2 on a bad bag).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from tog_sim import constants as C
from tog_sim.bags import BagError, read_rosbags
from tog_sim.config import ConfigError, load_config
from tog_sim.env import EnvConfig
from tog_sim.graph import GraphSimulation, mjcf_sha256
from tog_sim.topics import stamp_to_ns


def _by_name(msg, names, field) -> np.ndarray:
    index = {n: k for k, n in enumerate(msg.name)}
    values = getattr(msg, field)
    return np.array([values[index[n]] for n in names], dtype=float)


def replay(bag: Path, config: EnvConfig) -> dict:
    """Re-simulate ``bag``; returns the deviation report."""
    contents = read_rosbags(bag, topics=("/joint_states", "/arm/effort_cmd", "/hand/joint_targets"))
    custom = contents.custom
    for key in ("object", "intent", "seed"):
        if key not in custom:
            raise BagError(f"{bag}: metadata lacks {key!r}: not a tog episode bag (or never closed)")
    fingerprint = json.loads(custom.get("checkpoint_fingerprint", "{}"))
    recorded_mjcf = fingerprint.get("mjcf_sha256")
    states = {stamp_to_ns(m.header.stamp): m for _, m in contents.messages.get("/joint_states", [])}
    efforts = {stamp_to_ns(m.header.stamp): m for _, m in contents.messages.get("/arm/effort_cmd", [])}
    targets = {stamp_to_ns(m.header.stamp): m for _, m in contents.messages.get("/hand/joint_targets", [])}
    if not states:
        raise BagError(f"{bag} holds no /joint_states")
    sim = GraphSimulation(config)
    sim.reset(custom["object"], custom["intent"], int(custom["seed"]))
    stamps = sorted(states)
    offset = stamps[0] - sim.time_ns  # the bag's clock kept running across earlier episodes
    worst, compared = 0.0, 0
    for stamp in stamps:
        expected = _by_name(states[stamp], C.ALL_JOINT_NAMES, "position")
        worst = max(worst, float(np.max(np.abs(sim.joint_state()[0] - expected))))
        compared += 1
        if sim.done or stamp not in efforts or stamp not in targets:
            break
        sim.step(_by_name(efforts[stamp], C.ARM_JOINT_NAMES, "effort"),
                 _by_name(targets[stamp], C.FINGER_JOINT_NAMES, "position"))
        if sim.time_ns + offset not in states:
            break
    return {
        "bag": str(bag), "object": custom["object"], "intent": custom["intent"], "seed": int(custom["seed"]),
        "states_compared": compared, "states_recorded": len(states),
        "max_joint_deviation_rad": worst,
        "mjcf_matches_recording": recorded_mjcf in (None, mjcf_sha256(config)),
        "recorded_success": custom.get("success"), "replayed_success": bool(sim.status().success),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ros2 run tog_sim replay", description=__doc__.splitlines()[0])
    parser.add_argument("bag", type=Path, help="episode bag directory (or its .mcap)")
    parser.add_argument("--env-config", default="", help="EnvConfig YAML the episode ran with (default: defaults)")
    parser.add_argument("--tolerance", type=float, default=0.0, help="largest deviation (rad) that passes")
    args = parser.parse_args(argv)
    try:
        config = load_config(EnvConfig, args.env_config or None)
        report = replay(args.bag, config)
    except (BagError, ConfigError, FileNotFoundError, KeyError, ValueError) as exc:
        print(f"replay: error: {exc}", file=sys.stderr)
        return 2
    if not report["mjcf_matches_recording"]:
        print("replay: warning: the bag was recorded with another MJCF; deviations are expected", file=sys.stderr)
    print(f"replayed {report['states_compared']} of {report['states_recorded']} states: largest joint "
          f"deviation {report['max_joint_deviation_rad']:.3e} rad")
    print(json.dumps(report))
    return 0 if report["max_joint_deviation_rad"] <= args.tolerance else 1


if __name__ == "__main__":
    sys.exit(main())
