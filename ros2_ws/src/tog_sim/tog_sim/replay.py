"""``ros2 run tog_sim replay BAG``: re-simulate a recorded episode and compare with the bag.

ROS-free: the bag is read with rosbags; the episode is reset from its recorded metadata
(object, intent, seed) and stepped, in lockstep, with the recorded ``/arm/effort_cmd`` and
``/hand/joint_targets`` of each state's stamp through ``GraphSimulation``, the code the sim
node runs. Prints the largest joint-position deviation from the recorded ``/joint_states``
as JSON (last line). On the same machine and MuJoCo build the replay is exact (0 rad).

Exit codes (one line ``replay: error: ...`` on stderr for 2-4, no traceback):
0 the largest deviation is within ``--tolerance`` (rad); 1 it exceeds it; 2 bad arguments, or
the bag path does not exist; 3 not a closed tog episode bag (a directory with no .mcap, no
metadata.yaml: never closed, ``bag_reindex`` rebuilds it; metadata without object, intent and
seed; no /joint_states); 4 the bag is damaged (its .mcap is truncated or garbled).
"""

from __future__ import annotations

import argparse
import json
import struct
import sys
from pathlib import Path

import numpy as np

from tog_ros.stamps import stamp_to_ns
from tog_sim import constants as C
from tog_sim.bags import BagError, read_rosbags
from tog_sim.config import ConfigError, load_config
from tog_sim.env_config import EnvConfig
from tog_sim.graph import GraphSimulation, mjcf_sha256

EXIT_WITHIN_TOLERANCE, EXIT_DEVIATION, EXIT_USAGE, EXIT_NOT_AN_EPISODE_BAG, EXIT_DAMAGED = 0, 1, 2, 3, 4


class ReplayRefused(Exception):
    """A bag that cannot be replayed: the reason, and the exit code that says which kind."""

    def __init__(self, code: int, message: str):
        super().__init__(message)
        self.code = code


def _read_bag(bag: Path):
    """The bag's states and commands, or ReplayRefused saying why it cannot be read."""
    from rosbags.rosbag2 import ReaderError
    from rosbags.serde import SerdeError

    if not bag.exists():
        raise ReplayRefused(EXIT_USAGE, f"{bag} does not exist: pass an episode bag directory (or its .mcap)")
    if bag.is_dir():
        if not any(bag.glob("*.mcap")):
            raise ReplayRefused(EXIT_NOT_AN_EPISODE_BAG, f"{bag} holds no .mcap file: not an MCAP episode bag")
        if not (bag / "metadata.yaml").is_file():
            raise ReplayRefused(EXIT_NOT_AN_EPISODE_BAG, f"{bag} has no metadata.yaml: the bag was never closed "
                                f"(its recorder was killed?); rebuild it with: ros2 run tog_sim bag_reindex {bag}")
    try:
        return read_rosbags(bag, topics=("/joint_states", "/arm/effort_cmd", "/hand/joint_targets"))
    except (ReaderError, SerdeError, EOFError, struct.error) as exc:
        raise ReplayRefused(EXIT_DAMAGED, f"{bag} is damaged and cannot be read ({exc}): its .mcap is truncated "
                            "or garbled; replay needs a whole bag") from exc


GRAPH_ENV_CONFIG = "package://tog_sim/config/env.yaml"
"""The graph's env (the sim node's ``env_config`` in tog_bringup/config/graph.yaml): bags recorded
from the graph replay in it unless ``--env-config`` names another."""


def _by_name(msg, names, field) -> np.ndarray:
    index = {n: k for k, n in enumerate(msg.name)}
    values = getattr(msg, field)
    return np.array([values[index[n]] for n in names], dtype=float)


def replay(bag: Path, config: EnvConfig) -> dict:
    """Re-simulate ``bag``; returns the deviation report."""
    bag = Path(bag)
    contents = _read_bag(bag)
    custom = contents.custom
    for key in ("object", "intent", "seed"):
        if key not in custom:
            raise ReplayRefused(EXIT_NOT_AN_EPISODE_BAG, f"{bag}: metadata lacks {key!r}: not a tog episode bag")
    fingerprint = json.loads(custom.get("checkpoint_fingerprint", "{}"))
    recorded_mjcf = fingerprint.get("mjcf_sha256")
    states = {stamp_to_ns(m.header.stamp): m for _, m in contents.messages.get("/joint_states", [])}
    efforts = {stamp_to_ns(m.header.stamp): m for _, m in contents.messages.get("/arm/effort_cmd", [])}
    targets = {stamp_to_ns(m.header.stamp): m for _, m in contents.messages.get("/hand/joint_targets", [])}
    if not states:
        raise ReplayRefused(EXIT_NOT_AN_EPISODE_BAG, f"{bag} holds no /joint_states")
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
    parser.add_argument("--env-config", default=GRAPH_ENV_CONFIG,
                        help="EnvConfig YAML the episode ran with (default: the graph's, tog_sim/config/env.yaml)")
    parser.add_argument("--tolerance", type=float, default=0.0, help="largest deviation (rad) that passes")
    args = parser.parse_args(argv)
    try:
        config = load_config(EnvConfig, args.env_config or None)  # "": EnvConfig's defaults
        report = replay(args.bag, config)
    except ReplayRefused as exc:
        print(f"replay: error: {exc}", file=sys.stderr)
        return exc.code
    except (BagError, ConfigError, FileNotFoundError, KeyError, ValueError) as exc:
        print(f"replay: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if not report["mjcf_matches_recording"]:
        print("replay: warning: the bag was recorded with another MJCF; deviations are expected", file=sys.stderr)
    print(f"replayed {report['states_compared']} of {report['states_recorded']} states: largest joint "
          f"deviation {report['max_joint_deviation_rad']:.3e} rad")
    print(json.dumps(report))
    return EXIT_WITHIN_TOLERANCE if report["max_joint_deviation_rad"] <= args.tolerance else EXIT_DEVIATION


if __name__ == "__main__":
    sys.exit(main())
