"""Reader for the real ContactPose layout (and the helpers the synthetic writer shares).

Layout (``shared/specs/contactpose_format.md``; facebookresearch/ContactPose ``utilities``)::

    <root>/contactpose_data/full{p}_{intent}/{object}/annotations.json
    <root>/object_models/{object}.ply                      (millimetres; optional)

``annotations.json``: ``hands`` = [left, right], each ``{valid, moving, joints: 21 x 3}``;
``frames[i]`` = ``{object_pose_optimized, oTw, hTo: [pose per hand]}``, a pose being
``{translation: [3], rotation: [w, x, y, z]}``. A static hand's joints are in the object
frame (m). A moving hand's joints are relative to the hand root and map to the object frame
with oTh = inverse(hTo) of a frame; this reader uses ``frame_index`` (default 0).

Each valid hand with finite keypoints is one grasp record. Hands with NaN (or null)
keypoints are skipped and counted; malformed or truncated files raise AnnotationError naming
the file and the field.
"""

from __future__ import annotations

import json
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tog_sim.objects import ObjectModel, quat_to_matrix

from .geometry import sample_object_surface
from .keypoints import NUM_KEYPOINTS

SYNTHETIC_MARKER = "SYNTHETIC"
SYNTHETIC_METADATA = "synthetic_metadata.json"
DATA_DIR = "contactpose_data"
HANDS = ("left", "right")
_RECORDING_RE = re.compile(r"^full(\d+)_(use|handoff)$")
EXPECTED_LAYOUT = "<root>/contactpose_data/full{p}_{use|handoff}/{object}/annotations.json"


class AnnotationError(ValueError):
    """A malformed annotations.json: the message names the file and the field."""


class NotContactPoseError(ValueError):
    """The directory is not a ContactPose root: the message says what was expected."""


@dataclass(frozen=True)
class GraspRecord:
    """One hand's grasp of one object in one recording."""

    participant: int
    object_name: str
    intent: str
    hand: str
    """'left' or 'right'."""
    keypoints_m: np.ndarray
    """(21, 3) keypoints in the object frame (m), OpenPose hand order."""
    moving: bool
    two_handed: bool
    source: Path


@dataclass
class ContactPoseDataset:
    """What the reader found: the grasp records and what it skipped."""

    root: Path
    records: list[GraspRecord]
    availability: dict[str, tuple[str, ...]]
    """object -> intents that exist for it (from the directories present)."""
    recordings: int
    skipped_nan_hands: int
    invalid_hands: int
    """Hands flagged not valid (the missing hand of one-handed grasps)."""
    synthetic: bool
    metadata: dict | None = None
    alignments: dict[str, dict] = field(default_factory=dict)
    """object -> alignment report of its .ply model onto our primitive (when aligned)."""


def recording_dir(root: str | Path, participant: int, intent: str, object_name: str) -> Path:
    """Directory of one recording inside a dataset root."""
    return Path(root) / DATA_DIR / f"full{participant}_{intent}" / object_name


def pose_to_matrix(pose: dict, where: str, field: str = "pose") -> np.ndarray:
    """4x4 matrix of a ContactPose pose ``{translation: [3], rotation: [w, x, y, z]}``.

    ``where`` (the file) and ``field`` name the pose in error messages.
    """
    if not isinstance(pose, dict):
        raise AnnotationError(f"{where}: field '{field}': expected a pose with translation and rotation, "
                              f"got {str(pose)[:60]}")
    t = _numbers(pose.get("translation"), (3,), f"{where}: field '{field}.translation'")
    q = _numbers(pose.get("rotation"), (4,), f"{where}: field '{field}.rotation'")
    norm = float(np.linalg.norm(q))
    if not np.isfinite(norm) or norm < 1e-9:
        raise AnnotationError(f"{where}: field '{field}.rotation': not a quaternion (w, x, y, z): {q.tolist()}")
    m = np.eye(4)
    m[:3, :3] = quat_to_matrix(q / norm)
    m[:3, 3] = t
    return m


def matrix_to_pose(m: np.ndarray) -> dict:
    """ContactPose pose dict of a 4x4 rigid transform."""
    r = np.asarray(m)[:3, :3]
    w = np.sqrt(max(1e-12, 1.0 + np.trace(r))) / 2.0
    q = np.array([w, (r[2, 1] - r[1, 2]) / (4 * w), (r[0, 2] - r[2, 0]) / (4 * w), (r[1, 0] - r[0, 1]) / (4 * w)])
    if w < 1e-3:  # near 180 degrees: use the robust eigenvector form
        k = np.array([[r[0, 0] - r[1, 1] - r[2, 2], r[1, 0] + r[0, 1], r[2, 0] + r[0, 2], r[2, 1] - r[1, 2]],
                      [r[1, 0] + r[0, 1], r[1, 1] - r[0, 0] - r[2, 2], r[2, 1] + r[1, 2], r[0, 2] - r[2, 0]],
                      [r[2, 0] + r[0, 2], r[2, 1] + r[1, 2], r[2, 2] - r[0, 0] - r[1, 1], r[1, 0] - r[0, 1]],
                      [r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1], r[0, 0] + r[1, 1] + r[2, 2]]]) / 3
        vals, vecs = np.linalg.eigh(k)
        x, y, z, w = vecs[:, int(np.argmax(vals))]
        q = np.array([w, x, y, z])
    q /= np.linalg.norm(q)
    return {"translation": np.round(np.asarray(m)[:3, 3], 9).tolist(), "rotation": np.round(q, 12).tolist()}


def _numbers(value, shape: tuple[int, ...], where: str, allow_null: bool = False) -> np.ndarray:
    """Array of the given shape from JSON numbers; raise AnnotationError naming ``where``."""
    if value is None:
        raise AnnotationError(f"{where}: missing")
    try:
        if allow_null:
            value = [[np.nan if v is None else v for v in row] if isinstance(row, list) else row for row in value]
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise AnnotationError(f"{where}: expected numbers of shape {shape}, got {str(value)[:60]}") from None
    if arr.shape != shape:
        raise AnnotationError(f"{where}: expected shape {shape}, got {arr.shape}")
    return arr


def find_data_dir(root: str | Path) -> Path:
    """The directory holding the full{p}_{intent} recordings, or NotContactPoseError."""
    root = Path(root)
    if not root.is_dir():
        raise NotContactPoseError(f"{root} does not exist or is not a directory; expected a ContactPose root "
                                  f"laid out as {EXPECTED_LAYOUT}")
    for candidate in (root / DATA_DIR, root):
        if candidate.is_dir() and any(_RECORDING_RE.match(p.name) for p in candidate.iterdir() if p.is_dir()):
            return candidate
    found = sorted(p.name for p in root.iterdir())[:8]
    raise NotContactPoseError(
        f"{root} is not a ContactPose root: expected {EXPECTED_LAYOUT} (or the full{{p}}_{{intent}} "
        f"directories directly inside it); found {found or 'an empty directory'}"
    )


def read_annotations(path: Path, participant: int, intent: str, object_name: str,
                     frame_index: int = 0) -> tuple[list[GraspRecord], int, int]:
    """Grasp records of one annotations.json, and the counts of NaN-skipped and invalid hands."""
    try:
        text = path.read_text()
    except OSError as exc:
        raise AnnotationError(f"{path}: cannot be read: {exc}") from exc
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise AnnotationError(f"{path}: not valid JSON (malformed or truncated) at line {exc.lineno} "
                              f"column {exc.colno}: {exc.msg}") from None
    if not isinstance(data, dict):
        raise AnnotationError(f"{path}: expected a JSON object with 'hands' and 'frames'")
    hands = data.get("hands")
    if not isinstance(hands, list) or len(hands) != 2:
        raise AnnotationError(f"{path}: field 'hands' must be a list of 2 hands (left, right), got {str(hands)[:60]}")
    parsed = []
    invalid = 0
    for index, hand in enumerate(hands):
        if not isinstance(hand, dict):
            raise AnnotationError(f"{path}: field 'hands[{index}]': expected an object with valid, moving, joints")
        for key in ("valid", "moving"):
            if key not in hand or not isinstance(hand[key], bool):
                raise AnnotationError(f"{path}: field 'hands[{index}].{key}': expected true or false, "
                                      f"got {hand.get(key)!r}")
        if not hand["valid"]:
            invalid += 1
            continue
        joints = _numbers(hand.get("joints"), (NUM_KEYPOINTS, 3), f"{path}: field 'hands[{index}].joints'",
                          allow_null=True)
        parsed.append((index, hand["moving"], joints))
    records, nan_skipped = [], 0
    two_handed = len(parsed) == 2
    for index, moving, joints in parsed:
        if moving:
            frames = data.get("frames")
            if not isinstance(frames, list) or not frames:
                raise AnnotationError(f"{path}: field 'frames' must be a non-empty list for a moving hand")
            if not 0 <= frame_index < len(frames):
                raise AnnotationError(f"{path}: field 'frames' has {len(frames)} frames, frame_index {frame_index}")
            hto = frames[frame_index].get("hTo") if isinstance(frames[frame_index], dict) else None
            if not isinstance(hto, list) or len(hto) != 2:
                raise AnnotationError(f"{path}: field 'frames[{frame_index}].hTo' must list a pose per hand")
            oth = np.linalg.inv(pose_to_matrix(hto[index], str(path), f"frames[{frame_index}].hTo[{index}]"))
            joints = joints @ oth[:3, :3].T + oth[:3, 3]
        if not np.isfinite(joints).all():
            nan_skipped += 1
            continue
        records.append(GraspRecord(participant, object_name, intent, HANDS[index], joints, moving, two_handed, path))
    return records, nan_skipped, invalid


def read_contactpose(root: str | Path, objects: tuple[str, ...] | None = None, frame_index: int = 0,
                     align_models: bool = True) -> ContactPoseDataset:
    """Read every recording under ``root`` (optionally only ``objects``).

    Where ``<root>/object_models/{object}.ply`` exists and ``object`` is one of tog_sim's
    objects, the keypoints are mapped into our primitive's frame by ``align_object_model``
    and the alignment (with its residual) is reported in ``alignments``.
    """
    from tog_sim.objects import OBJECTS

    data_dir = find_data_dir(root)
    root = data_dir.parent if data_dir.name == DATA_DIR else data_dir
    records: list[GraspRecord] = []
    availability: dict[str, set[str]] = {}
    n_recordings = nan_skipped = invalid = 0
    for rec_dir in sorted(data_dir.iterdir()):
        match = _RECORDING_RE.match(rec_dir.name)
        if not match or not rec_dir.is_dir():
            continue
        participant, intent = int(match.group(1)), match.group(2)
        for obj_dir in sorted(rec_dir.iterdir()):
            if not obj_dir.is_dir() or (objects is not None and obj_dir.name not in objects):
                continue
            path = obj_dir / "annotations.json"
            if not path.is_file():
                raise AnnotationError(f"{path}: missing (every {EXPECTED_LAYOUT} directory needs one)")
            recs, nan_count, invalid_count = read_annotations(path, participant, intent, obj_dir.name, frame_index)
            availability.setdefault(obj_dir.name, set()).add(intent)
            records += recs
            nan_skipped += nan_count
            invalid += invalid_count
            n_recordings += 1
    synthetic = (root / SYNTHETIC_MARKER).is_file()
    metadata = json.loads((root / SYNTHETIC_METADATA).read_text()) if (root / SYNTHETIC_METADATA).is_file() else None
    alignments: dict[str, dict] = {}
    if align_models and (root / "object_models").is_dir():
        for name in sorted(availability):
            ply = root / "object_models" / f"{name}.ply"
            if name in OBJECTS and ply.is_file():
                alignment = align_object_model(read_ply_vertices(ply) / 1000.0, OBJECTS[name])
                alignments[name] = alignment.report()
                records = [_apply_alignment(r, alignment) if r.object_name == name else r for r in records]
    if nan_skipped:
        warnings.warn(f"{root}: skipped {nan_skipped} hand(s) with NaN keypoints", stacklevel=2)
    return ContactPoseDataset(root, records, {k: tuple(sorted(v)) for k, v in availability.items()},
                              n_recordings, nan_skipped, invalid, synthetic, metadata, alignments)


def read_ply_vertices(path: str | Path) -> np.ndarray:
    """Vertex positions (N, 3) of an ASCII or binary little-endian PLY file (file units)."""
    path = Path(path)
    raw = path.read_bytes()
    end = raw.find(b"end_header")
    if not raw.startswith(b"ply") or end < 0:
        raise ValueError(f"{path}: not a PLY file (no 'ply' magic or 'end_header')")
    header = raw[:end].decode("ascii", errors="replace").splitlines()
    body = raw[raw.index(b"\n", end) + 1:]
    fmt = next((line.split()[1] for line in header if line.startswith("format")), "")
    n_vertices, props, in_vertex = 0, [], False
    types = {"float": "f4", "float32": "f4", "double": "f8", "float64": "f8", "uchar": "u1", "uint8": "u1",
             "char": "i1", "int8": "i1", "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
             "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4"}
    for line in header:
        parts = line.split()
        if parts[:2] == ["element", "vertex"]:
            n_vertices, in_vertex = int(parts[2]), True
        elif parts[:1] == ["element"]:
            in_vertex = False
        elif parts[:1] == ["property"] and in_vertex:
            if parts[1] == "list":
                raise ValueError(f"{path}: list properties on vertices are not supported")
            props.append((parts[2], types[parts[1]]))
    names = [p[0] for p in props]
    if not {"x", "y", "z"} <= set(names):
        raise ValueError(f"{path}: vertex element has no x, y, z properties (has {names})")
    if fmt == "ascii":
        rows = body.decode("ascii").split("\n")[:n_vertices]
        table = np.array([[float(v) for v in row.split()[: len(props)]] for row in rows])
        return table[:, [names.index(a) for a in "xyz"]]
    if fmt == "binary_little_endian":
        dtype = np.dtype([(n, "<" + t) for n, t in props])
        table = np.frombuffer(body, dtype=dtype, count=n_vertices)
        return np.stack([table[a].astype(float) for a in "xyz"], axis=1)
    raise ValueError(f"{path}: PLY format {fmt!r} not supported (ascii or binary_little_endian)")


@dataclass(frozen=True)
class ObjectAlignment:
    """x_ours = scale * rotation @ (x_model - model_center) + ours_center, and its residual."""

    rotation: np.ndarray
    scale: float
    model_center: np.ndarray
    ours_center: np.ndarray
    residual_m: float
    """Mean |signed distance| of the aligned model vertices to our primitive's surface (m)."""

    def apply(self, points: np.ndarray) -> np.ndarray:
        return self.scale * (np.asarray(points) - self.model_center) @ self.rotation.T + self.ours_center

    def report(self) -> dict:
        return {"rotation": np.round(self.rotation, 6).tolist(), "scale": round(self.scale, 6),
                "model_center_m": np.round(self.model_center, 6).tolist(),
                "ours_center_m": np.round(self.ours_center, 6).tolist(), "residual_m": round(self.residual_m, 6)}


def align_object_model(vertices_m: np.ndarray, obj: ObjectModel, seed: int = 0) -> ObjectAlignment:
    """Align a real object model (vertices in m) to our primitive by principal axes and extent.

    Centres are matched, principal axes matched in order of extent, the scale set by the ratio
    of RMS extents; of the four proper sign choices of the axes the one with the smallest
    residual (mean |surface distance| of the mapped vertices) is kept.
    """
    ours = sample_object_surface(obj, 4000, np.random.default_rng(seed))
    verts = np.asarray(vertices_m, dtype=float)
    c_model, c_ours = verts.mean(axis=0), ours.mean(axis=0)
    val_m, vec_m = np.linalg.eigh(np.cov((verts - c_model).T))
    val_o, vec_o = np.linalg.eigh(np.cov((ours - c_ours).T))
    scale = float(np.sqrt(val_o.sum() / max(val_m.sum(), 1e-18)))
    best = None
    for signs in ((1, 1, 1), (-1, -1, 1), (-1, 1, -1), (1, -1, -1)):
        rotation = vec_o @ np.diag(signs) @ vec_m.T
        if np.linalg.det(rotation) < 0:
            rotation = vec_o @ np.diag(signs) @ np.diag([1, 1, -1]) @ vec_m.T
        mapped = scale * (verts - c_model) @ rotation.T + c_ours
        residual = float(np.abs(obj.surface_distance(mapped)).mean())
        if best is None or residual < best.residual_m:
            best = ObjectAlignment(rotation, scale, c_model, c_ours, residual)
    return best


def _apply_alignment(record: GraspRecord, alignment: ObjectAlignment) -> GraspRecord:
    return GraspRecord(record.participant, record.object_name, record.intent, record.hand,
                       alignment.apply(record.keypoints_m), record.moving, record.two_handed, record.source)
