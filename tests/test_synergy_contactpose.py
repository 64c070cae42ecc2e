"""ContactPose reader on a fixture in the real layout, bad input, and object-model alignment."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from tog_sim.objects import OBJECTS, quat_to_matrix
from tog_synergy.contactpose import (
    AnnotationError,
    NotContactPoseError,
    align_object_model,
    matrix_to_pose,
    pose_to_matrix,
    read_contactpose,
    read_ply_vertices,
)
from tog_synergy.geometry import sample_object_surface

FIXTURE = Path(__file__).parent / "fixtures" / "contactpose"


@pytest.fixture(scope="module")
def dataset():
    with pytest.warns(UserWarning, match="NaN"):
        return read_contactpose(FIXTURE)


def _records(ds, participant, intent, obj):
    return [r for r in ds.records if (r.participant, r.intent, r.object_name) == (participant, intent, obj)]


def test_reader_counts_and_availability(dataset):
    assert dataset.recordings == 5
    assert len(dataset.records) == 5  # 1 + 1 + 2 (two-handed) + 0 (NaN) + 1 (left only)
    assert dataset.skipped_nan_hands == 1
    assert dataset.invalid_hands == 4
    assert dataset.availability == {"hammer": ("handoff", "use"), "flashlight": ("handoff", "use"),
                                    "light_bulb": ("use",)}
    assert not dataset.synthetic


def test_static_hand_is_in_object_frame(dataset):
    (rec,) = _records(dataset, 1, "use", "hammer")
    assert rec.hand == "right" and not rec.moving and not rec.two_handed
    np.testing.assert_allclose(rec.keypoints_m, np.load(FIXTURE / "expected_hammer_keypoints.npy"), atol=1e-8)


def test_moving_hand_maps_through_inverse_hTo(dataset):
    (rec,) = _records(dataset, 1, "handoff", "hammer")
    assert rec.moving
    np.testing.assert_allclose(rec.keypoints_m, np.load(FIXTURE / "expected_hammer_keypoints.npy"), atol=1e-7)


def test_two_handed_and_missing_hand(dataset):
    recs = _records(dataset, 2, "use", "flashlight")
    assert sorted(r.hand for r in recs) == ["left", "right"] and all(r.two_handed for r in recs)
    (left_only,) = _records(dataset, 3, "use", "light_bulb")
    assert left_only.hand == "left" and not left_only.two_handed
    assert _records(dataset, 2, "handoff", "flashlight") == []  # the NaN hand


def _copy(tmp_path: Path) -> Path:
    root = tmp_path / "cp"
    shutil.copytree(FIXTURE, root)
    return root


def test_truncated_json_names_the_file(tmp_path):
    root = _copy(tmp_path)
    path = root / "contactpose_data" / "full1_use" / "hammer" / "annotations.json"
    path.write_text(path.read_text()[:500])
    with pytest.raises(AnnotationError, match=r"full1_use/hammer/annotations.json.*not valid JSON"):
        read_contactpose(root)


@pytest.mark.parametrize(
    "mutate, field",
    [
        (lambda d: d["hands"][1].update(joints=[[0.0, 0.0, 0.0]] * 20), r"hands\[1\]\.joints"),
        (lambda d: d["hands"][1].pop("valid"), r"hands\[1\]\.valid"),
        (lambda d: d.pop("hands"), "'hands'"),
        (lambda d: d["frames"][0]["hTo"][1].update(rotation=[1, 0]), r"hTo\[1\]\.rotation"),
    ],
)
def test_malformed_fields_are_named(tmp_path, mutate, field):
    root = _copy(tmp_path)
    path = root / "contactpose_data" / "full1_handoff" / "hammer" / "annotations.json"
    data = json.loads(path.read_text())
    mutate(data)
    path.write_text(json.dumps(data))
    with pytest.raises(AnnotationError, match=field) as info:
        read_contactpose(root)
    assert "full1_handoff/hammer/annotations.json" in str(info.value)


def test_not_contactpose_directory_says_what_was_expected(tmp_path):
    (tmp_path / "something_else").mkdir()
    with pytest.raises(NotContactPoseError, match=r"contactpose_data/full\{p\}_\{use\|handoff\}/\{object\}/annotations.json"):
        read_contactpose(tmp_path)
    with pytest.raises(NotContactPoseError, match="does not exist"):
        read_contactpose(tmp_path / "missing")


def test_pose_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.normal(size=4)
        m = np.eye(4)
        m[:3, :3] = quat_to_matrix(q / np.linalg.norm(q))
        m[:3, 3] = rng.normal(size=3)
        np.testing.assert_allclose(pose_to_matrix(matrix_to_pose(m), "x"), m, atol=1e-8)


def _write_ply(path: Path, vertices_mm: np.ndarray, binary: bool) -> None:
    header = (f"ply\nformat {'binary_little_endian' if binary else 'ascii'} 1.0\nelement vertex {len(vertices_mm)}\n"
              "property float x\nproperty float y\nproperty float z\nelement face 0\n"
              "property list uchar int vertex_indices\nend_header\n")
    if binary:
        path.write_bytes(header.encode() + vertices_mm.astype("<f4").tobytes())
    else:
        path.write_text(header + "\n".join(" ".join(f"{v:.5f}" for v in row) for row in vertices_mm) + "\n")


@pytest.mark.parametrize("binary", [False, True])
def test_object_model_alignment_recovers_a_known_transform(tmp_path, binary):
    hammer = OBJECTS["hammer"]
    ours = sample_object_surface(hammer, 3000, np.random.default_rng(1))
    angle = 0.9
    rot = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    model_m = 1.1 * ours @ rot.T + [0.3, -0.2, 0.1]  # the "real" model: rotated, scaled, shifted
    ply = tmp_path / "hammer.ply"
    _write_ply(ply, model_m * 1000.0, binary)
    verts = read_ply_vertices(ply) / 1000.0
    np.testing.assert_allclose(verts, model_m, atol=1e-5)
    alignment = align_object_model(verts, hammer)
    assert alignment.residual_m < 0.002
    assert abs(alignment.scale - 1 / 1.1) < 0.03
    back = alignment.apply(model_m[:200])
    assert np.abs(hammer.surface_distance(back)).mean() < 0.002


def test_reader_applies_alignment_when_a_model_is_present(tmp_path):
    root = _copy(tmp_path)
    (root / "object_models").mkdir()
    ours = sample_object_surface(OBJECTS["hammer"], 2000, np.random.default_rng(2))
    _write_ply(root / "object_models" / "hammer.ply", (ours + [0.01, 0.02, 0.0]) * 1000.0, binary=False)
    with pytest.warns(UserWarning, match="NaN"):
        ds = read_contactpose(root)
    assert ds.alignments["hammer"]["residual_m"] < 0.002
    (rec,) = _records(ds, 1, "use", "hammer")
    np.testing.assert_allclose(rec.keypoints_m, np.load(FIXTURE / "expected_hammer_keypoints.npy") - [0.01, 0.02, 0.0],
                               atol=3e-3)
