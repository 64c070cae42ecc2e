"""``ros2 run tog_sim bag_summary DIR``: a table of the episode bags in DIR, and a grasp-point plot.

For every bag: object, intent, success, lift height, distances from the final grasp point
to the intent's target and to the other one. A bag that was never closed (its writer
died) is listed as ``incomplete`` with what could be read (message counts, the last episode
status in the flushed chunks). ``--plot PNG`` draws the final grasp points of each object
against its two targets (object frame, top view). ROS-free: bags are read with mcap.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from tog_ros.stamps import join_by_stamp
from tog_sim import constants as C
from tog_sim.bags import BagError, read_mcap
from tog_sim.objects import OBJECT_NAMES


def grasp_point(observer, joint_state, objects, object_name: str, intent: str) -> np.ndarray:
    """Final grasp point (object frame, m) from a recorded state, through the robot interface's
    own measurements (``tog_sim.robot.Observer``, the policy node's path)."""
    poses = {n: p for n, p in zip(objects.names, objects.poses)}
    object_poses = [(np.array([poses[o].position.x, poses[o].position.y, poses[o].position.z]),
                     np.array([poses[o].orientation.w, poses[o].orientation.x, poses[o].orientation.y,
                               poses[o].orientation.z])) for o in OBJECT_NAMES]
    names = list(joint_state.name)
    observer.load(dict(zip(names, joint_state.position)), dict(zip(names, joint_state.velocity)), object_poses)
    m = observer.measurements(OBJECT_NAMES.index(object_name), C.INTENTS.index(intent))
    return m.grasp_point_in_object()[0]


def summarize(folder: Path) -> list[dict]:
    """One row per bag directory under ``folder`` (sorted by name)."""
    from tog_sim.env_config import EnvConfig
    from tog_sim.robot import Observer

    observer = None
    rows = []
    for bag in sorted(p for p in Path(folder).iterdir() if p.is_dir() and any(p.glob("*.mcap"))):
        try:
            got = read_mcap(bag, topics=("/episode_status", "/joint_states", "/objects"))
        except BagError as exc:
            rows.append({"bag": bag.name, "complete": False, "error": str(exc)})
            continue
        status = [m for _, m in got.messages.get("/episode_status", [])]
        last = status[-1] if status else None
        row = {"bag": bag.name, "complete": got.complete, "error": got.error,
               "counts": got.counts, "object": got.custom.get("object", last.object_name if last else "?"),
               "intent": got.custom.get("intent", C.INTENTS[last.intention] if last else "?"),
               # a bag rebuilt by bag_reindex after its writer died has no outcome: None, shown RECOVERED
               "success": got.custom["success"] == "true" if got.complete and "success" in got.custom else None,
               "recovered": got.custom.get("recovered_by") == "bag_reindex",
               "lift_height_m": last.lift_height_m if last else float("nan"),
               "distance_to_intent_target_m": last.distance_to_target_m if last else float("nan"),
               "distance_to_other_target_m": last.distance_to_other_target_m if last else float("nan"),
               "steps": last.step if last else 0}
        steps = join_by_stamp({t: [m for _, m in got.messages.get(t, [])] for t in ("/joint_states", "/objects")})
        if steps and row["object"] in OBJECT_NAMES and row["intent"] in C.INTENTS:
            if observer is None:
                observer = Observer(EnvConfig())
            final_step = steps[max(steps)]
            row["grasp_point_obj"] = grasp_point(observer, final_step["/joint_states"], final_step["/objects"],
                                                 row["object"], row["intent"]).tolist()
        rows.append(row)
    return rows


def table(rows: list[dict]) -> str:
    lines = [f"{'bag':<48} {'object':<11} {'intent':<8} {'result':<10} {'lift m':>7} {'d_intent m':>10} "
             f"{'d_other m':>9} {'steps':>5}"]
    for r in rows:
        if "counts" not in r:
            lines.append(f"{r['bag']:<48} unreadable: {r['error']}")
            continue
        result = ("INCOMPLETE" if not r["complete"] else "RECOVERED" if r["success"] is None
                  else "SUCCESS" if r["success"] else "failed")
        lines.append(f"{r['bag']:<48} {r['object']:<11} {r['intent']:<8} {result:<10} {r['lift_height_m']:>7.3f} "
                     f"{r['distance_to_intent_target_m']:>10.3f} {r['distance_to_other_target_m']:>9.3f} "
                     f"{r['steps']:>5}")
        if not r["complete"]:
            lines.append(f"{'':<48}   read {sum(r['counts'].values())} messages before: {r['error']}")
    return "\n".join(lines)


def plot(rows: list[dict], targets_path: str, out: Path) -> None:
    """Final grasp points against the two targets of each object (object frame, x-y)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from tog_sim.objects import get_object
    from tog_sim.robot import load_targets

    targets = load_targets(targets_path)
    fig, axes = plt.subplots(1, len(OBJECT_NAMES), figsize=(4 * len(OBJECT_NAMES), 4))
    for k, (ax, name) in enumerate(zip(axes, OBJECT_NAMES)):
        obj = get_object(name)
        grid = np.stack(np.meshgrid(np.linspace(-0.1, 0.1, 120), np.linspace(-0.18, 0.15, 200)), -1)
        pts = np.concatenate([grid, np.zeros(grid.shape[:2] + (1,))], -1)
        ax.contourf(grid[..., 0], grid[..., 1], obj.surface_distance(pts) < 0, levels=[0.5, 1], colors=["0.85"])
        for i, (intent, marker) in enumerate(zip(C.INTENTS, ("o", "s"))):
            ax.scatter(*targets[k, i, :2], marker="*", s=250, color=f"C{i}", edgecolor="k", label=f"{intent} target")
            pts = [r["grasp_point_obj"] for r in rows if r.get("object") == name and r.get("intent") == intent
                   and "grasp_point_obj" in r]
            if pts:
                pts = np.array(pts)
                ax.scatter(pts[:, 0], pts[:, 1], marker=marker, color=f"C{i}", alpha=0.7,
                           label=f"{intent} grasps ({len(pts)})")
        ax.set_title(name)
        ax.set_xlabel("x (m, object frame)")
        ax.set_ylabel("y (m)")
        ax.set_aspect("equal")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=110)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ros2 run tog_sim bag_summary", description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path)
    parser.add_argument("--plot", type=Path, help="write the grasp-point figure to this PNG")
    parser.add_argument("--targets", default="", help="targets file the episodes used (default: placeholders)")
    parser.add_argument("--json", action="store_true", help="print the rows as JSON too")
    args = parser.parse_args(argv)
    if not args.folder.is_dir():
        print(f"bag_summary: error: {args.folder} is not a directory", file=sys.stderr)
        return 2
    rows = summarize(args.folder)
    if not rows:
        print(f"bag_summary: no bags under {args.folder}", file=sys.stderr)
        return 1
    print(table(rows))
    if args.plot:
        plot(rows, args.targets, args.plot)
        print(f"wrote {args.plot}")
    if args.json:
        print(json.dumps(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
