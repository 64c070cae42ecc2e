"""Grasp targets: grasp points, k-means intent separation on the synthetic set, single intent, I/O."""

import json

import numpy as np
import pytest

from tog_sim.objects import OBJECTS
from tog_synergy.config import GeneratorConfig
from tog_synergy.contactpose import GraspRecord, read_contactpose
from tog_synergy.synthetic import generate_dataset
from tog_synergy.targets import (
    compute_object_targets,
    compute_targets,
    grasp_points,
    load_targets,
    save_targets,
)


@pytest.fixture(scope="module")
def synthetic_records(tmp_path_factory):
    root = tmp_path_factory.mktemp("targets")
    generate_dataset(GeneratorConfig(n_participants=12, include_diversity_shapes=False, seed=3), root)
    return read_contactpose(root).records


def test_grasp_point_is_mean_of_thumb_index_middle_tips():
    kp = np.zeros((21, 3))
    kp[4], kp[8], kp[12] = [0.03, 0, 0], [0, 0.03, 0], [0, 0, 0.03]
    kp[16] = [1.0, 1.0, 1.0]  # the ring tip does not count
    np.testing.assert_allclose(grasp_points(kp), [0.01, 0.01, 0.01])


@pytest.mark.filterwarnings("ignore:object ")
def test_kmeans_separates_the_intents_on_the_synthetic_set(synthetic_records):
    targets = compute_targets(synthetic_records, random_state=0)
    assert targets["synthetic"] is True
    hammer = targets["objects"]["hammer"]
    # use grasps are all on the handle, handoff grasps mostly on the head (+y end)
    assert hammer["handoff"][1] > hammer["use"][1] + 0.05
    assert OBJECTS["hammer"].part_surface_distance("handle", np.array(hammer["use"])) < 0.05
    # purity is reported, not a bound; with all use grasps on the handle it stays well above chance
    assert hammer["purity"]["use"] >= 0.6 and hammer["purity"]["handoff"] >= 0.6
    # flashlight and light bulb: 65 % of the use grasps on one part, 65 % of the handoff ones on the
    # other (GeneratorConfig.placement); each cluster's majority is its own intent (no fallback), and
    # the use target lies nearer the use part than the handoff target does, and vice versa
    placement = GeneratorConfig().placement
    for name in ("flashlight", "light_bulb"):
        entry = targets["objects"][name]
        assert entry["n_grasps"] == sum(r.object_name == name for r in synthetic_records)
        assert "majority_conflict" not in entry, entry
        for intent, other in (("use", "handoff"), ("handoff", "use")):
            part = max(placement[name][intent], key=placement[name][intent].get)
            distance = OBJECTS[name].part_surface_distance
            assert distance(part, np.array(entry[intent])) < distance(part, np.array(entry[other])), (name, intent)


def test_single_intent_object_warns_and_gives_one_target():
    pts = np.random.default_rng(0).normal(size=(10, 3))
    with pytest.warns(UserWarning, match="one intent"):
        out = compute_object_targets(pts, ["use"] * 10, "mug")
    assert "handoff" not in out and np.allclose(out["use"], pts.mean(0), atol=1e-6)
    assert out["cluster_sizes"] == {"use": 10}


@pytest.mark.filterwarnings("ignore:object ")
def test_targets_round_trip_and_bad_file(tmp_path, synthetic_records):
    targets = compute_targets(synthetic_records, random_state=0)
    path = tmp_path / "targets.json"
    save_targets(targets, path)
    loaded = load_targets(path)
    for name in ("hammer", "flashlight", "light_bulb"):
        for intent in ("use", "handoff"):
            np.testing.assert_allclose(loaded[name][intent], targets["objects"][name][intent])
    path.write_text(json.dumps({"objects": {"hammer": {"use": [1, 2]}}}))
    with pytest.raises(ValueError, match=r"hammer\.use"):
        load_targets(path)


def test_weak_separation_is_flagged():
    rng = np.random.default_rng(1)
    pts = rng.normal(0, 0.01, (40, 3))
    with pytest.warns(UserWarning, match="barely separate"):
        out = compute_object_targets(pts, ["use", "handoff"] * 20, "x")
    assert out["low_purity"] is True


@pytest.mark.filterwarnings("ignore:object .x.. the clusters barely")
def test_same_majority_in_both_clusters_still_gives_both_targets():
    rng = np.random.default_rng(0)
    pts = np.concatenate([rng.normal(0, 0.01, (20, 3)), rng.normal(1, 0.01, (20, 3))])
    intents = ["use"] * 15 + ["handoff"] * 5 + ["use"] * 12 + ["handoff"] * 8
    with pytest.warns(UserWarning, match="same majority"):
        out = compute_object_targets(pts, intents, "x")
    assert set(out["purity"]) == {"use", "handoff"}


def test_records_type_is_what_compute_targets_reads():
    rec = GraspRecord(1, "hammer", "use", "right", np.zeros((21, 3)), False, False, None)
    with pytest.warns(UserWarning):
        out = compute_targets([rec], objects=("hammer",))
    assert out["objects"]["hammer"]["use"] == [0.0, 0.0, 0.0]
