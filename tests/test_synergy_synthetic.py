"""Synthetic human-grasp generator: configured statistics, contact distances, layout, determinism."""

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from tog_sim.objects import OBJECTS
from tog_synergy.config import GeneratorConfig
from tog_synergy.contactpose import SYNTHETIC_MARKER, SYNTHETIC_METADATA, read_contactpose
from tog_synergy.grasp_types import GRASP_TYPES
from tog_synergy.keypoints import FINGERTIPS
from tog_synergy.synthetic import (
    SIDECAR,
    dataset_statistics,
    generate_dataset,
    stratified_labels,
)

SMALL = GeneratorConfig(n_participants=8, include_diversity_shapes=False, left_handed_participants=(3,))


@pytest.fixture(scope="module")
def small_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("synthetic")
    generate_dataset(SMALL, root)
    return root


def test_at_least_six_taxonomy_types_with_distinct_couplings():
    assert len(GRASP_TYPES) >= 6
    assert len({t.feix_id for t in GRASP_TYPES.values()}) == len(GRASP_TYPES)
    c = np.linspace(0, 1, 11)
    curves = {name: np.concatenate([t.finger_path.angles(c).ravel(), t.thumb_path.angles(c).ravel()])
              for name, t in GRASP_TYPES.items()}
    names = list(curves)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            differs = np.abs(curves[a] - curves[b]).max() > 0.05
            assert differs or GRASP_TYPES[a].touching != GRASP_TYPES[b].touching, (a, b)
    # nonlinear: the PIP is not a fixed multiple of the MCP along any path
    for t in GRASP_TYPES.values():
        a = t.finger_path.angles(c[1:])
        ratio = (a[:, 1] - a[0, 1]) / np.maximum(a[:, 0] - a[0, 0], 1e-9)
        assert np.ptp(ratio[1:]) > 0.05, t.name


def test_marker_metadata_and_reader_flag(small_root):
    assert "SYNTHETIC" in (small_root / SYNTHETIC_MARKER).read_text()
    meta = json.loads((small_root / SYNTHETIC_METADATA).read_text())
    assert meta["synthetic"] is True and meta["seed"] == SMALL.seed and meta["config"]["n_participants"] == 8
    ds = read_contactpose(small_root)
    assert ds.synthetic and ds.recordings == 3 * 2 * 8
    assert ds.metadata["counts"]["grasps"] == len(ds.records)
    assert {r.hand for r in ds.records if r.participant == 3} == {"left"}
    assert any(r.moving for r in ds.records)


def test_placement_mix_follows_config(small_root):
    stats = dataset_statistics(small_root)
    for obj, intents in SMALL.placement.items():
        for intent, mix in intents.items():
            counts = stats["placement"][obj][intent]
            assert sum(counts.values()) == SMALL.n_participants
            for part, p in mix.items():
                assert abs(counts.get(part, 0) - p * SMALL.n_participants) < 1.0, (obj, intent, part, counts)


def test_grasp_type_mix_follows_config(small_root):
    stats = dataset_statistics(small_root)
    substitutions = json.loads((small_root / SYNTHETIC_METADATA).read_text())["type_substitutions"]
    for cell, mix in SMALL.part_grasp_types.items():
        counts = stats["grasp_types_per_part"].get(cell, {})
        n = sum(counts.values())
        swapped = sum(1 for s in substitutions if f"{s['object']}/{s['part']}" == cell)
        for gtype, p in mix.items():
            assert abs(counts.get(gtype, 0) - p * n) < 1.0 + swapped, (cell, counts)


def test_infeasible_type_is_substituted_and_recorded(tmp_path, monkeypatch):
    import tog_synergy.synthetic as synthetic

    real = synthetic.synthesize_grasp

    def no_power_sphere(obj, part, gtype, *args):
        if gtype.name == "power_sphere":
            raise synthetic.GenerationError("power_sphere does not fit (test)")
        return real(obj, part, gtype, *args)

    monkeypatch.setattr(synthetic, "synthesize_grasp", no_power_sphere)
    cfg = GeneratorConfig(
        n_participants=2, include_diversity_shapes=False,
        placement={"hammer": {"use": {"handle": 1.0}, "handoff": {"handle": 1.0}}},
        part_grasp_types={"hammer/handle": {"power_sphere": 0.5, "lateral_pinch": 0.5}},
    )
    meta = generate_dataset(cfg, tmp_path)
    subs = meta["type_substitutions"]
    assert subs and all(s["planned"] == "power_sphere" and s["used"] == "lateral_pinch" for s in subs)
    assert meta["counts"]["type_substitutions"] == len(subs) == 2  # half of the 4 handle grasps


def test_touching_fingertips_within_3mm_and_nothing_inside(small_root):
    ds = read_contactpose(small_root)
    checked = 0
    for rec in ds.records:
        obj = OBJECTS[rec.object_name]
        sidecar = json.loads((rec.source.parent / SIDECAR).read_text())
        (labels,) = [h for h in sidecar["hands"] if h["hand"] == rec.hand]
        touching = GRASP_TYPES[labels["grasp_type"]].touching
        tips = rec.keypoints_m[[FINGERTIPS[f] for f in touching]]
        d = obj.surface_distance(tips)
        assert (d >= -1e-5).all() and (d <= SMALL.contact_tolerance_m + 1e-5).all(), (rec.source, d)
        assert (obj.surface_distance(rec.keypoints_m) >= -1e-5).all(), rec.source
        checked += len(touching)
    assert checked > 100


def test_same_seed_gives_identical_files(tmp_path):
    cfg = GeneratorConfig(n_participants=2, include_diversity_shapes=False)

    def digest(root: Path) -> str:
        h = hashlib.sha256()
        for p in sorted(root.rglob("*")):
            if p.is_file():
                h.update(str(p.relative_to(root)).encode() + p.read_bytes())
        return h.hexdigest()

    generate_dataset(cfg, tmp_path / "a")
    generate_dataset(cfg, tmp_path / "b")
    assert digest(tmp_path / "a") == digest(tmp_path / "b")


def test_stratified_labels_exact_counts():
    labels = stratified_labels({"head": 0.75, "handle": 0.25}, 50, np.random.default_rng(0))
    assert labels.count("head") in (37, 38) and len(labels) == 50


def test_config_rejects_bad_mix():
    with pytest.raises(ValueError, match="sum to 1"):
        GeneratorConfig(placement={"hammer": {"use": {"handle": 0.5}}})
