"""Synthetic human grasps, written in the real ContactPose layout.

The real ContactPose cannot be fetched here, so this seeded generator builds a stand-in that
the rest of the pipeline reads through the same reader. What it does, per grasp:

1. a participant hand (``hand_model``: anthropometric segment lengths, per-participant size,
   breadth, spread and handedness);
2. a grasp type from the GRASP taxonomy (``grasp_types``) with its own nonlinear joint paths
   and per-grasp style noise;
3. a placement on a part of the object (tog_sim.objects geometry and frame) chosen by the
   configured placement mix, with the hand's approach and roll drawn around the surface frame;
4. closing: every chain (thumb, four fingers) moves along its path; when a phalanx touches the
   surface its joints stop and the distal joints keep closing (as a real finger wraps), until
   the fingertip stops ``fingertip_gap_m`` from the surface. A grasp is kept only if every
   touching fingertip ends within ``contact_tolerance_m`` of the surface and no keypoint,
   phalanx sample or palm point is inside the object; otherwise a new placement is drawn.

Besides the three task objects it grasps a set of other primitives (cylinders, spheres,
boxes) so the posture set is diverse. The dataset root carries a ``SYNTHETIC`` marker and
``synthetic_metadata.json``; each recording carries a ``synthetic_grasp.json`` sidecar with
its labels (grasp type, part, fingertip distances), which the real data does not have.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tog_sim.config import to_dict
from tog_sim.objects import OBJECTS, ObjectModel, Primitive

from .config import GeneratorConfig
from .contactpose import SYNTHETIC_MARKER, SYNTHETIC_METADATA, matrix_to_pose, recording_dir
from .geometry import SurfaceFrame, sample_part_frame
from .grasp_types import GRASP_TYPES, GraspType
from .hand_model import (
    LONG_FINGERS,
    HandShape,
    chain_sample_segments,
    finger_chain,
    palm_center,
    palm_points,
    sample_hand_shape,
    thumb_chain,
)
from .keypoints import FINGER_KEYPOINTS

GENERATOR_VERSION = "1"
SIDECAR = "synthetic_grasp.json"
CHAINS: tuple[str, ...] = ("thumb",) + LONG_FINGERS
_Z_TO_Y = (0.7071067811865476, -0.7071067811865476, 0.0, 0.0)
_IDENTITY = (1.0, 0.0, 0.0, 0.0)
_GRID = 40
_REFINE = 12
_SETTLE_STEPS = 11
_SETTLE_RANGE_RAD = 0.5
# Human joint ranges the settling search stays inside (rad).
FINGER_JOINT_RANGE = np.array([[0.0, 1.7], [0.0, 1.9], [0.0, 1.4]])
THUMB_JOINT_RANGE = np.array([[-0.2, 1.4], [-0.3, 1.2], [0.0, 1.2], [0.0, 1.4]])


def _shape(name: str, kind: str, size: tuple[float, ...], quat=_IDENTITY) -> ObjectModel:
    return ObjectModel(name, (Primitive(name, kind, size, (0.0, 0.0, 0.0), quat, 0.1, "body"),), {})


DIVERSITY_SHAPES: dict[str, tuple[ObjectModel, str]] = {
    model.name: (model, family)
    for model, family in (
        (_shape("syn_cylinder_r008", "cylinder", (0.008, 0.08), _Z_TO_Y), "thin_cylinder"),
        (_shape("syn_cylinder_r011", "cylinder", (0.011, 0.09), _Z_TO_Y), "thin_cylinder"),
        (_shape("syn_capsule_r010", "capsule", (0.010, 0.07), _Z_TO_Y), "thin_cylinder"),
        (_shape("syn_cylinder_r015", "cylinder", (0.015, 0.09), _Z_TO_Y), "medium_cylinder"),
        (_shape("syn_cylinder_r018", "cylinder", (0.018, 0.10), _Z_TO_Y), "medium_cylinder"),
        (_shape("syn_capsule_r016", "capsule", (0.016, 0.08), _Z_TO_Y), "medium_cylinder"),
        (_shape("syn_cylinder_r022", "cylinder", (0.022, 0.10), _Z_TO_Y), "medium_cylinder"),
        (_shape("syn_cylinder_r026", "cylinder", (0.026, 0.10), _Z_TO_Y), "large_cylinder"),
        (_shape("syn_cylinder_r032", "cylinder", (0.032, 0.10), _Z_TO_Y), "large_cylinder"),
        (_shape("syn_cylinder_r038", "cylinder", (0.038, 0.10), _Z_TO_Y), "large_cylinder"),
        (_shape("syn_capsule_r030", "capsule", (0.030, 0.08), _Z_TO_Y), "large_cylinder"),
        (_shape("syn_sphere_r026", "sphere", (0.026,)), "small_sphere"),
        (_shape("syn_sphere_r029", "sphere", (0.029,)), "small_sphere"),
        (_shape("syn_sphere_r032", "sphere", (0.032,)), "small_sphere"),
        (_shape("syn_sphere_r040", "sphere", (0.040,)), "large_sphere"),
        (_shape("syn_sphere_r044", "sphere", (0.044,)), "large_sphere"),
        (_shape("syn_sphere_r048", "sphere", (0.048,)), "large_sphere"),
        (_shape("syn_sphere_r052", "sphere", (0.052,)), "large_sphere"),
        (_shape("syn_box_thin", "box", (0.04, 0.06, 0.008)), "box"),
        (_shape("syn_box_bar", "box", (0.012, 0.07, 0.012)), "box"),
        (_shape("syn_box_block", "box", (0.02, 0.045, 0.02)), "box"),
        (_shape("syn_box_flat", "box", (0.05, 0.035, 0.012)), "box"),
        (_shape("syn_box_wide", "box", (0.03, 0.06, 0.016)), "box"),
    )
}
TWO_HANDED_FAMILIES: tuple[str, ...] = ("large_cylinder", "large_sphere")


class GenerationError(RuntimeError):
    """The generator could not place a grasp; the message names the object, part and type."""


@dataclass(frozen=True)
class SyntheticGrasp:
    """One generated right-hand grasp."""

    keypoints_hand: np.ndarray
    """(21, 3) keypoints in the right-hand frame (m)."""
    rotation: np.ndarray
    """(3, 3) hand-to-object rotation."""
    translation: np.ndarray
    """(3,) wrist position in the object frame (m)."""
    grasp_type: str
    part: str
    fingertip_distances_m: dict[str, float]
    """Signed distance of each touching fingertip to the object surface (m)."""
    attempts: int

    @property
    def keypoints_object(self) -> np.ndarray:
        return self.keypoints_hand @ self.rotation.T + self.translation


@dataclass(frozen=True)
class _Style:
    finger_amplitude: np.ndarray  # (5,)
    warp_scale: np.ndarray  # (5,) per chain
    abduction: np.ndarray  # (4,) extra abduction of the long fingers
    palm_arch: float


def _sample_style(gtype: GraspType, shape: HandShape, rng: np.random.Generator, std: float) -> _Style:
    return _Style(
        finger_amplitude=np.clip(rng.normal(1.0, std, 5), 0.8, 1.2),
        warp_scale=np.clip(rng.normal(1.0, 2 * std, 5), 0.7, 1.3),
        abduction=np.asarray(gtype.abduction_rad) * shape.spread_scale + rng.normal(0.0, 0.04, 4),
        palm_arch=float(np.clip(gtype.palm_arch + rng.normal(0.0, 0.1), 0.0, 1.0)),
    )


class _Chain:
    """Closing path and kinematics of one chain of one hand in one grasp."""

    def __init__(self, name: str, gtype: GraspType, shape: HandShape, style: _Style):
        self.name = name
        i = CHAINS.index(name)
        self.amplitude = float(style.finger_amplitude[i])
        self.warp = float(style.warp_scale[i])
        if name == "thumb":
            self.path = gtype.thumb_path
            self.joint_segments = np.array([1, 1, 2, 3])
            self.joint_range = THUMB_JOINT_RANGE
            self.flex_toward = None
            self._fk = lambda a: thumb_chain(shape, a, self.flex_toward)
        else:
            self.path = gtype.finger_path
            self.amplitude *= gtype.finger_amplitude[LONG_FINGERS.index(name)]
            self.joint_segments = np.array([1, 2, 3])
            self.joint_range = FINGER_JOINT_RANGE
            abd, arch = float(style.abduction[i - 1]), style.palm_arch
            self._fk = lambda a: finger_chain(shape, name, a, abd, arch)
        self.sample_segments = chain_sample_segments()

    def angles(self, closure: np.ndarray) -> np.ndarray:
        return self.path.angles(closure, self.amplitude, self.warp)

    def samples(self, angles: np.ndarray) -> np.ndarray:
        return self._fk(angles)[1]

    def joints(self, angles: np.ndarray) -> np.ndarray:
        return self._fk(angles)[0]


def _close_chain(chain: _Chain, to_object, sdf, c_end: float, gap: float) -> tuple[np.ndarray, bool]:
    """Close ``chain`` from c = 0 to ``c_end``, stopping phalanges at contact.

    Returns the final joint angles and whether the fingertip stopped at the surface.
    """
    n_joints = len(chain.joint_segments)
    frozen = np.zeros(n_joints, dtype=bool)
    frozen_values = np.zeros(n_joints)
    is_tip = chain.sample_segments == 4
    offset = np.where(is_tip, gap, 0.0)
    c_start = 0.0
    angles = chain.angles(np.array([0.0]))[0]
    for _ in range(4):
        frozen_segment = int(chain.joint_segments[frozen].max()) if frozen.any() else 0
        moving = (chain.sample_segments > frozen_segment) & (chain.sample_segments > 0)

        def evaluate(cs: np.ndarray, state=(frozen, frozen_values, moving)):  # this stage's state
            ang = chain.angles(cs)
            ang[:, state[0]] = state[1][state[0]]
            d = sdf(to_object(chain.samples(ang))) - offset
            return ang, np.where(state[2], d, np.inf)

        cs = np.linspace(c_start, c_end, _GRID)
        ang, d = evaluate(cs)
        hit = (d <= 0.0).any(axis=1)
        if not hit.any():
            return ang[-1], False
        first = int(np.argmax(hit))
        if first == 0:
            return ang[0], bool(d[0, is_tip].min() <= 1e-9)
        lo, hi = cs[first - 1], cs[first]
        for _ in range(2):
            sub = np.linspace(lo, hi, _REFINE)
            _, dsub = evaluate(sub)
            k = int(np.argmax((dsub <= 0.0).any(axis=1)))
            lo, hi = sub[max(k - 1, 0)], sub[k]
        ang_lo, _ = evaluate(np.array([lo]))
        _, d_hi = evaluate(np.array([hi]))
        angles = ang_lo[0]
        sample = int(np.argmin(d_hi[0]))
        segment = int(chain.sample_segments[sample])
        if segment >= 3:  # the tip or the distal phalanx touches: nothing further can close
            return angles, segment == 4
        newly = chain.joint_segments <= segment
        frozen_values[newly] = angles[newly]
        frozen |= newly
        c_start = float(lo)
    return angles, False


def _settle_tip(chain: _Chain, angles: np.ndarray, to_object, sdf, gap: float, tolerance: float) -> np.ndarray | None:
    """Bring the fingertip onto the surface by the smallest change of the chain's last three joints.

    After closing, a phalanx can lie on the surface with the tip lifted off it (a flat pad on a
    sphere). People then adjust the distal joints; this grid search does the same: it keeps
    every phalanx outside the object and puts the tip within [0, tolerance] of the surface.
    Returns None when no such posture is within reach.
    """
    k = 3
    offsets = np.linspace(-_SETTLE_RANGE_RAD, _SETTLE_RANGE_RAD, _SETTLE_STEPS)
    grid = np.stack(np.meshgrid(*([offsets] * k), indexing="ij"), -1).reshape(-1, k)
    candidates = np.repeat(angles[None], len(grid), axis=0)
    candidates[:, -k:] += grid
    low, high = chain.joint_range[-k:, 0], chain.joint_range[-k:, 1]
    inside = ((candidates[:, -k:] >= low) & (candidates[:, -k:] <= high)).all(axis=1)
    candidates = candidates[inside]
    d = sdf(to_object(chain.samples(candidates)))
    is_tip = chain.sample_segments == 4
    moving = chain.sample_segments > 0
    ok = (d[:, moving & ~is_tip] >= 0.0).all(axis=1)
    tip = d[:, is_tip][:, 0]
    ok &= (tip >= 0.25 * gap) & (tip <= tolerance - 0.25 * gap)
    if not ok.any():
        return None
    cost = np.linalg.norm(candidates - angles, axis=1) + np.abs(tip - gap) * 10.0
    return candidates[np.flatnonzero(ok)[int(np.argmin(cost[ok]))]]


def _hand_rotation(frame: SurfaceFrame, gtype: GraspType, shape: HandShape, rng: np.random.Generator,
                   cfg: GeneratorConfig) -> np.ndarray:
    """Hand-to-object rotation: palm (+z) facing the surface, radial (+x) along the part's axis.

    Around that: the participant's habitual pitch and tilt (HandShape.approach_*), a per-grasp
    tilt of the approach and a roll about it.
    """
    tilt_axis = np.cross(frame.normal, rng.normal(size=3))
    tilt_axis /= np.linalg.norm(tilt_axis)
    tilt = abs(rng.normal(0.0, cfg.approach_tilt_std_rad))
    z_hand = -_rotate(frame.normal, tilt_axis, tilt)
    if gtype.placement == "palm":
        roll = rng.normal(0.0, cfg.roll_std_rad) + (np.pi if rng.random() < 0.5 else 0.0)
    else:
        roll = rng.uniform(-np.pi, np.pi)
    x_hand = frame.axis - (frame.axis @ z_hand) * z_hand
    x_hand = _rotate(x_hand / np.linalg.norm(x_hand), z_hand, roll)
    y_hand = np.cross(z_hand, x_hand)
    rotation = np.stack([x_hand, y_hand, z_hand], axis=1)
    cp, sp = math.cos(shape.approach_pitch_rad), math.sin(shape.approach_pitch_rad)
    cy, sy = math.cos(shape.approach_yaw_rad), math.sin(shape.approach_yaw_rad)
    habit = np.array([[1, 0, 0], [0, cp, -sp], [0, sp, cp]]) @ np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    return rotation @ habit


def _rotate(v: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues rotation of v about the unit axis."""
    return v * math.cos(angle) + np.cross(axis, v) * math.sin(angle) + axis * (axis @ v) * (1 - math.cos(angle))


def synthesize_grasp(obj: ObjectModel, part: str, gtype: GraspType, shape: HandShape,
                     rng: np.random.Generator, cfg: GeneratorConfig) -> SyntheticGrasp:
    """One right-hand grasp of ``gtype`` on ``obj``/``part``; raise GenerationError if none fits."""
    sdf = obj.surface_distance
    for attempt in range(1, cfg.max_attempts + 1):
        style = _sample_style(gtype, shape, rng, cfg.style_std)
        chains = {name: _Chain(name, gtype, shape, style) for name in CHAINS}
        frame = sample_part_frame(obj, part, rng)
        rotation = _hand_rotation(frame, gtype, shape, rng, cfg)
        if gtype.placement == "palm":
            anchor_hand = palm_center(shape, style.palm_arch)
            anchor_object = frame.point + cfg.palm_gap_m * frame.normal
        else:
            tips = [chains[f].joints(chains[f].angles(np.array([0.9])))[0, -1] for f in gtype.touching]
            anchor_hand = np.mean(tips, axis=0)
            depth = min(float(np.linalg.norm(frame.point - frame.center)), gtype.pinch_depth_max_m)
            anchor_object = frame.point - depth * frame.normal
        translation = anchor_object - rotation @ anchor_hand
        # Opposition: the thumb pad turns to face the part's centre line.
        center_hand = rotation.T @ (frame.center - translation)
        cmc = chains["thumb"].joints(chains["thumb"].angles(np.array([0.0])))[0, 0]
        chains["thumb"].flex_toward = (center_hand - cmc) / np.linalg.norm(center_hand - cmc)
        palm = palm_points(shape, style.palm_arch)
        open_points = np.concatenate(
            [palm] + [chains[f].samples(chains[f].angles(np.array([0.0])))[0] for f in CHAINS]
        )
        clearance = float(sdf(open_points @ rotation.T + translation).min())
        if clearance < 0.0:  # back the open hand out along the surface normal
            translation = translation + (0.001 - clearance) * frame.normal
            if float(sdf(open_points @ rotation.T + translation).min()) < 0.0:
                continue

        def to_object(points: np.ndarray, rotation=rotation, translation=translation) -> np.ndarray:
            return points @ rotation.T + translation

        final: dict[str, np.ndarray] = {}
        ok = True
        for name in CHAINS:
            touching = name in gtype.touching
            c_end = 1.0 if touching else gtype.passive_closure
            angles, tip_contact = _close_chain(chains[name], to_object, sdf, c_end, cfg.fingertip_gap_m)
            if touching:
                tip = float(sdf(to_object(chains[name].joints(angles[None])[0, -1])))
                if not (tip_contact and 0.0 <= tip <= cfg.contact_tolerance_m):
                    settled = _settle_tip(chains[name], angles, to_object, sdf, cfg.fingertip_gap_m,
                                          cfg.contact_tolerance_m)
                    if settled is None:
                        ok = False
                        break
                    angles = settled
            final[name] = angles
        if not ok:
            continue
        keypoints = np.zeros((21, 3))  # the wrist (0) is the hand frame's origin
        for name in CHAINS:  # exactly the chains that were closed and checked
            keypoints[list(FINGER_KEYPOINTS[name])] = chains[name].joints(final[name][None])[0]
        all_samples = np.concatenate([palm] + [chains[f].samples(final[f][None])[0] for f in CHAINS])
        if float(sdf(to_object(all_samples)).min()) < -1e-6:
            continue
        tips = {f: float(sdf(to_object(keypoints[FINGER_KEYPOINTS[f][-1]]))) for f in gtype.touching}
        if any(not (-1e-6 <= d <= cfg.contact_tolerance_m) for d in tips.values()):
            continue
        return SyntheticGrasp(keypoints, rotation, translation, gtype.name, part, tips, attempt)
    raise GenerationError(
        f"no valid {gtype.name} grasp on {obj.name}/{part} in {cfg.max_attempts} attempts "
        f"(hand length {shape.hand_length_m:.3f} m); check part_grasp_types / family_grasp_types"
    )


def _grasp_with_substitution(model: ObjectModel, entry: dict, mix: dict[str, float], shape: HandShape,
                             rng: np.random.Generator, cfg: GeneratorConfig, substitutions: list[dict]) -> SyntheticGrasp:
    """The planned grasp type; if this hand cannot perform it on this part, the next most likely
    type of the cell's mix, then any other taxonomy type (recorded in ``substitutions``, so the
    type mix stays auditable)."""
    planned = entry["grasp_type"]
    order = [planned] + sorted((t for t in mix if t != planned), key=lambda t: (-mix[t], t))
    order += [t for t in GRASP_TYPES if t not in order]
    errors = []
    for gname in order:
        try:
            grasp = synthesize_grasp(model, entry["part"], GRASP_TYPES[gname], shape, rng, cfg)
        except GenerationError as exc:
            errors.append(str(exc))
            continue
        if gname != planned:
            substitutions.append({"object": entry["object"], "part": entry["part"], "participant": entry["participant"],
                                  "intent": entry["intent"], "planned": planned, "used": gname})
        return grasp
    raise GenerationError("; ".join(errors))


def stratified_labels(mix: dict[str, float], n: int, rng: np.random.Generator) -> list[str]:
    """``n`` labels whose counts follow ``mix`` exactly (largest remainder), in random order."""
    names = sorted(mix)
    exact = np.array([mix[k] * n for k in names])
    counts = np.floor(exact).astype(int)
    for i in np.argsort(-(exact - counts), kind="stable")[: n - counts.sum()]:
        counts[i] += 1
    labels = [name for name, c in zip(names, counts) for _ in range(c)]
    return [labels[i] for i in rng.permutation(n)]


def _all_objects(cfg: GeneratorConfig) -> dict[str, tuple[ObjectModel, str | None]]:
    objects: dict[str, tuple[ObjectModel, str | None]] = {name: (OBJECTS[name], None) for name in cfg.placement}
    if cfg.include_diversity_shapes:
        objects.update({name: (model, family) for name, (model, family) in DIVERSITY_SHAPES.items()})
    return objects


def _pose(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = rotation, translation
    return m


def _round(a: np.ndarray) -> list:
    return np.round(np.asarray(a, dtype=float), 7).tolist()


def generate_dataset(cfg: GeneratorConfig, root: str | Path) -> dict:
    """Write the synthetic ContactPose-layout dataset under ``root``; return its metadata."""
    root = Path(root)
    for name in cfg.placement:
        if name not in OBJECTS:
            raise ValueError(f"placement names unknown object {name!r}; objects: {', '.join(OBJECTS)}")
    rng = np.random.default_rng(cfg.seed)
    participants = range(1, cfg.n_participants + 1)
    shapes = {
        p: sample_hand_shape(rng, cfg.hand_length_mean_m, cfg.hand_length_std_m,
                             "left" if p in cfg.left_handed_participants else "right")
        for p in participants
    }
    objects = _all_objects(cfg)
    # Plan every recording (object, intent, participant) -> part and grasp type, stratified.
    plan: list[dict] = []
    for name, (model, family) in objects.items():
        per_part_slots: dict[str, list[int]] = {}
        for intent in ("use", "handoff"):
            placement_mix = cfg.placement[name][intent] if family is None else {"body": 1.0}
            for part in placement_mix:
                model.part_primitives(part)  # raises, listing the parts, if the config names a wrong one
            parts = stratified_labels(placement_mix, cfg.n_participants, rng)
            for p, part in zip(participants, parts):
                per_part_slots.setdefault(part, []).append(len(plan))
                plan.append({"object": name, "intent": intent, "participant": p, "part": part, "family": family})
        for part, slots in per_part_slots.items():
            mix = cfg.part_grasp_types[f"{name}/{part}"] if family is None else cfg.family_grasp_types[family]
            for slot, gname in zip(slots, stratified_labels(mix, len(slots), rng)):
                plan[slot]["grasp_type"] = gname
    counts = {"recordings": 0, "grasps": 0, "two_handed": 0, "moving_hands": 0, "attempts": 0}
    substitutions: list[dict] = []
    for entry in plan:
        model, family = objects[entry["object"]]
        shape = shapes[entry["participant"]]
        mix = cfg.part_grasp_types[f"{entry['object']}/{entry['part']}"] if family is None else cfg.family_grasp_types[family]
        two_handed = entry["family"] in TWO_HANDED_FAMILIES and rng.random() < cfg.two_handed_fraction
        main = _grasp_with_substitution(model, entry, mix, shape, rng, cfg, substitutions)
        hands: list[tuple[str, SyntheticGrasp]] = [(shape.handedness, main)]
        if two_handed:
            other = "left" if shape.handedness == "right" else "right"
            hands.append((other, _grasp_with_substitution(model, entry, mix, shape, rng, cfg, substitutions)))
        _write_recording(root, entry, hands, rng, cfg)
        counts["recordings"] += 1
        counts["grasps"] += len(hands)
        counts["two_handed"] += int(two_handed)
        counts["attempts"] += sum(g.attempts for _, g in hands)
    counts["moving_hands"] = _count_moving(root, plan)
    counts["type_substitutions"] = len(substitutions)
    metadata = {
        "synthetic": True,
        "description": "Synthetic human grasps generated by tog_synergy.synthetic in the ContactPose layout; "
        "not real human data.",
        "generator_version": GENERATOR_VERSION,
        "seed": cfg.seed,
        "config": to_dict(cfg),
        "objects": {n: (f or "task_object") for n, (_, f) in objects.items()},
        "counts": counts,
        "type_substitutions": substitutions,
        "participants": {str(p): {"hand_length_m": round(s.hand_length_m, 5), "handedness": s.handedness,
                                  "spread_scale": round(s.spread_scale, 4),
                                  "approach_pitch_rad": round(s.approach_pitch_rad, 4),
                                  "approach_yaw_rad": round(s.approach_yaw_rad, 4)}
                         for p, s in shapes.items()},
    }
    (root / SYNTHETIC_MARKER).write_text(
        "This dataset is SYNTHETIC: generated by tog_synergy.synthetic (seed "
        f"{cfg.seed}), written in the ContactPose layout. It is not real human data.\n"
    )
    (root / SYNTHETIC_METADATA).write_text(json.dumps(metadata, indent=1, sort_keys=True))
    return metadata


def _count_moving(root: Path, plan: list[dict]) -> int:
    total = 0
    for entry in plan:
        ann = json.loads((recording_dir(root, entry["participant"], entry["intent"], entry["object"])
                          / "annotations.json").read_text())
        total += sum(1 for h in ann["hands"] if h["valid"] and h["moving"])
    return total


def _write_recording(root: Path, entry: dict, hands: list[tuple[str, SyntheticGrasp]],
                     rng: np.random.Generator, cfg: GeneratorConfig) -> None:
    """annotations.json (real layout) and the synthetic_grasp.json sidecar of one recording."""
    mirror = np.diag([-1.0, 1.0, 1.0])
    hand_entries = [{"valid": False, "moving": False, "joints": np.zeros((21, 3)).tolist()} for _ in range(2)]
    hTo = [_pose(np.eye(3), np.zeros(3)) for _ in range(2)]
    labels = []
    for side, grasp in hands:
        index = 0 if side == "left" else 1
        keypoints_hand, rotation, translation = grasp.keypoints_hand, grasp.rotation, grasp.translation
        if side == "left":  # mirror the right-hand grasp across the object's x = 0 plane
            keypoints_hand = keypoints_hand @ mirror
            rotation, translation = mirror @ rotation @ mirror, mirror @ translation
        moving = bool(rng.random() < cfg.moving_fraction)
        if moving:
            joints = keypoints_hand
            hTo[index] = np.linalg.inv(_pose(rotation, translation))
        else:
            joints = keypoints_hand @ rotation.T + translation
        hand_entries[index] = {"valid": True, "moving": moving, "joints": _round(joints)}
        labels.append({"hand": side, "grasp_type": grasp.grasp_type, "part": grasp.part,
                       "fingertip_distances_m": {k: round(v, 7) for k, v in grasp.fingertip_distances_m.items()},
                       "attempts": grasp.attempts})
    frames = [{"object_pose_optimized": matrix_to_pose(np.eye(4)), "oTw": matrix_to_pose(np.eye(4)),
               "hTo": [matrix_to_pose(m) for m in hTo]} for _ in range(cfg.frames_per_recording)]
    directory = recording_dir(root, entry["participant"], entry["intent"], entry["object"])
    directory.mkdir(parents=True, exist_ok=True)
    (directory / "annotations.json").write_text(json.dumps({"hands": hand_entries, "frames": frames, "cameras": {}}))
    (directory / SIDECAR).write_text(json.dumps({"synthetic": True, "participant": entry["participant"],
                                                  "object": entry["object"], "intent": entry["intent"],
                                                  "hands": labels}, sort_keys=True))


def dataset_statistics(root: str | Path) -> dict:
    """Grasp-type mix, placement mix and fingertip contact distances, from the sidecars under ``root``."""
    from .contactpose import find_data_dir

    data_dir = find_data_dir(root)
    types: dict[str, int] = {}
    part_types: dict[str, dict[str, int]] = {}
    placement: dict[str, dict[str, dict[str, int]]] = {}
    distances: list[float] = []
    grasps = 0
    for sidecar in sorted(data_dir.glob(f"full*_*/*/{SIDECAR}")):
        entry = json.loads(sidecar.read_text())
        for hand in entry["hands"]:
            grasps += 1
            types[hand["grasp_type"]] = types.get(hand["grasp_type"], 0) + 1
            key = f"{entry['object']}/{hand['part']}"
            cell = part_types.setdefault(key, {})
            cell[hand["grasp_type"]] = cell.get(hand["grasp_type"], 0) + 1
            if entry["object"] in OBJECTS and hand is entry["hands"][0]:
                per_intent = placement.setdefault(entry["object"], {}).setdefault(entry["intent"], {})
                per_intent[hand["part"]] = per_intent.get(hand["part"], 0) + 1
            distances += list(hand["fingertip_distances_m"].values())
    d = np.asarray(distances)
    return {
        "grasps": grasps,
        "grasp_types": dict(sorted(types.items())),
        "grasp_types_per_part": {k: dict(sorted(v.items())) for k, v in sorted(part_types.items())},
        "placement": placement,
        "fingertip_contacts": int(d.size),
        "fingertip_distance_m": {"min": round(float(d.min()), 6), "mean": round(float(d.mean()), 6),
                                 "max": round(float(d.max()), 6)} if d.size else {},
    }
