"""Synergy models: save/load round trips, limits, numpy == torch, conditions, metrics, defaults."""

import json

import numpy as np
import pytest
import torch

from tog_sim.constants import FINGER_JOINTS
from tog_synergy.artifacts import default_path, default_postures_path, default_targets_path
from tog_synergy.config import VAEConfig
from tog_synergy.fit import beta_schedule, fit_pca, train_vae
from tog_synergy.metrics import latent_smoothness, reconstruction_rmse
from tog_synergy.models import CONDITION_NAMES, PCASynergy, condition_vectors, load_synergy
from tog_synergy.postures import load_retargeted_postures, nearest_posture_distance, save_retargeted_postures
from tog_synergy.targets import load_targets

LOWER = np.array([j.lower_rad for j in FINGER_JOINTS])
UPPER = np.array([j.upper_rad for j in FINGER_JOINTS])
FAST_VAE = VAEConfig(epochs=3, encoder_hidden=(32,), decoder_hidden=(16, 16))


@pytest.fixture(scope="module")
def postures():
    rng = np.random.default_rng(0)
    t = rng.uniform(0, 1, (300, 2))
    q = LOWER + (UPPER - LOWER) * np.clip(0.5 + 0.4 * np.sin(np.outer(t[:, 0], np.linspace(1, 2, 16)) + t[:, 1:]), 0, 1)
    return q.astype(np.float32)


def _latents_across_bounds(model, n=257):
    rng = np.random.default_rng(1)
    span = model.latent_high - model.latent_low
    return model.latent_low - 0.5 * span + 2.0 * span * rng.uniform(size=(n, model.latent_dim))


@pytest.mark.parametrize("kind", ["pca", "vae"])
def test_save_load_round_trip_and_limits(tmp_path, postures, kind):
    if kind == "pca":
        model = fit_pca(postures, 2, metadata={"synthetic": True})
    else:
        model, _ = train_vae(postures, 2, FAST_VAE, metadata={"synthetic": True})
    sha = model.save(tmp_path / f"{kind}.safetensors")
    loaded = load_synergy(tmp_path / f"{kind}.safetensors")
    assert loaded.kind == kind and loaded.latent_dim == 2 and loaded.sha256 == sha and loaded.metadata["synthetic"]
    np.testing.assert_array_equal(loaded.latent_low, model.latent_low)
    z = _latents_across_bounds(model)
    q = loaded.decode_numpy(z)
    assert q.shape == (len(z), 16)
    np.testing.assert_array_equal(q, model.decode_numpy(z))
    assert (q >= LOWER - 1e-6).all() and (q <= UPPER + 1e-6).all()
    qt = loaded.decode_torch(torch.as_tensor(z, dtype=torch.float32)).numpy()
    np.testing.assert_allclose(qt, q, atol=1e-6)
    np.testing.assert_allclose(loaded.encode(postures[:10]), model.encode(postures[:10]), atol=1e-6)


def test_decode_numpy_batch_sizes_do_not_share_results(postures):
    model, _ = train_vae(postures, 3, FAST_VAE)
    z = np.zeros((5, 3))
    a = model.decode_numpy(z).copy()
    model.decode_numpy(np.ones((7, 3)))
    b = model.decode_numpy(np.ones((5, 3)))
    assert not np.allclose(a, b) and a.shape == (5, 16)
    np.testing.assert_array_equal(model.decode_numpy(z), a)


def test_conditional_vae_needs_a_condition(tmp_path, postures):
    cfg = VAEConfig(epochs=2, encoder_hidden=(16,), decoder_hidden=(16,), conditional=True)
    names = [CONDITION_NAMES[i % len(CONDITION_NAMES)] for i in range(len(postures))]
    model, _ = train_vae(postures, 2, cfg, condition_vectors(names, len(names)))
    model.save(tmp_path / "c.safetensors")
    loaded = load_synergy(tmp_path / "c.safetensors")
    assert loaded.condition_dim == len(CONDITION_NAMES)
    with pytest.raises(ValueError, match="conditional"):
        loaded.decode_numpy(np.zeros((1, 2)))
    by_name = loaded.decode_numpy(np.zeros((2, 2)), "hammer")
    np.testing.assert_array_equal(by_name, loaded.decode_numpy(np.zeros((2, 2)), [0, 0]))
    np.testing.assert_array_equal(loaded.decode_numpy(np.zeros((1, 2)), "mug"), loaded.decode_numpy(np.zeros((1, 2)), "other"))
    qt = loaded.decode_torch(torch.zeros(2, 2), "hammer").numpy()
    np.testing.assert_allclose(qt, by_name, atol=1e-6)


def test_loader_rejects_non_artifacts(tmp_path):
    from safetensors.numpy import save_file

    save_file({"x": np.zeros(3, np.float32)}, str(tmp_path / "x.safetensors"))
    with pytest.raises(ValueError, match="not a tog_synergy artifact"):
        load_synergy(tmp_path / "x.safetensors")
    with pytest.raises(FileNotFoundError, match="synergy_pipeline"):
        load_synergy(tmp_path / "missing.safetensors")


def test_latent_from_action_maps_the_unit_box_onto_the_bounds(postures):
    model = fit_pca(postures, 2)
    np.testing.assert_allclose(model.latent_from_action([-1.0, 1.0]), [model.latent_low[0], model.latent_high[1]])
    np.testing.assert_allclose(model.latent_from_action([0.0, 3.0]),
                               [0.5 * (model.latent_low[0] + model.latent_high[0]), model.latent_high[1]])


def test_wrong_latent_shape_is_rejected(postures):
    model = fit_pca(postures, 3)
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        model.decode_numpy(np.zeros((4, 2)))


def test_pca_metrics_match_the_math():
    mean = 0.5 * (LOWER + UPPER)
    comp = np.zeros((1, 16))
    comp[0, 5] = 1.0  # moves one joint only
    model = PCASynergy(mean, comp, np.array([-0.2]), np.array([0.2]))
    s = latent_smoothness(model, points_per_axis=5)
    assert s["mean_neighbour_distance_rad"] == pytest.approx(0.1, abs=1e-6)  # 0.4 / 4 steps
    q = np.tile(mean, (3, 1))
    q[:, 5] += [0.1, -0.1, 0.0]
    q[:, 7] += [0.03, 0.0, 0.0]  # off the component: the only reconstruction error
    r = reconstruction_rmse(model, q)
    assert r["overall_rad"] == pytest.approx(np.sqrt(0.03**2 / 48), abs=1e-6)
    assert r["per_joint_rad"]["rh8d_index_medial"] == pytest.approx(0.0, abs=1e-6)


def test_cyclical_beta_schedule():
    cfg = VAEConfig(beta_max=1.0, beta_cycles=2, final_beta_fraction=0.2)
    total = 1000
    values = [beta_schedule(s, total, cfg) for s in range(total)]
    assert values[0] == 0.0 and values[200] == pytest.approx(1.0) and values[400] == 0.0
    assert values[100] == pytest.approx(0.5) and all(v == 1.0 for v in values[800:])


def test_postures_npz_round_trip_and_nearest_distance(tmp_path, postures):
    path = tmp_path / "p.npz"
    save_retargeted_postures({("hammer", "use"): postures[:5], ("hammer", "handoff"): postures[5:9]}, path)
    first = path.read_bytes()
    save_retargeted_postures({("hammer", "use"): postures[:5], ("hammer", "handoff"): postures[5:9]}, path)
    assert path.read_bytes() == first  # deterministic bytes
    loaded = load_retargeted_postures(path)
    np.testing.assert_array_equal(loaded[("hammer", "use")], postures[:5])
    d = nearest_posture_distance(postures[:5] + 0.0, loaded[("hammer", "use")])
    np.testing.assert_allclose(d, 0.0, atol=1e-3)


# --- the committed default artifacts ---------------------------------------------------------

@pytest.mark.parametrize("kind", ["vae", "pca"])
@pytest.mark.parametrize("dim", [1, 2, 3, 4, 5])
def test_default_artifacts_load_and_decode_within_limits(kind, dim):
    model = load_synergy(default_path(kind, dim))
    assert model.kind == kind and model.latent_dim == dim and model.metadata["synthetic"] is True
    assert len(model.sha256) == 64 and (model.latent_low < model.latent_high).all()
    q = model.decode_numpy(_latents_across_bounds(model))
    assert (q >= LOWER - 1e-6).all() and (q <= UPPER + 1e-6).all()


def test_default_targets_postures_and_report():
    targets = load_targets(default_targets_path())
    assert set(targets) == {"hammer", "flashlight", "light_bulb"}
    assert all(set(t) == {"use", "handoff"} for t in targets.values())
    raw = json.loads(default_targets_path().read_text())
    assert raw["synthetic"] is True
    postures = load_retargeted_postures(default_postures_path())
    assert all(len(postures[(o, i)]) > 10 for o in targets for i in ("use", "handoff"))
    report = json.loads((default_path("vae", 2).parent / "report.json").read_text())
    assert report["synthetic"] is True and "SYNTHETIC" in report["note"]
    assert report["dataset"]["grasps"] >= 2500
    assert load_synergy(default_path("vae", 2, conditional=True)).condition_dim == len(CONDITION_NAMES)


@pytest.mark.parametrize("kind", ["vae", "pca"])
def test_default_dim2_synergy_reaches_an_open_hand_and_a_closed_one(kind):
    """The policy must open the hand to approach and close it to lift, both inside the latent box
    (pipeline ``pregrasp_fraction``): without pre-grasp postures every decoded hand was half closed."""
    model = load_synergy(default_path(kind, 2))
    assert model.metadata["n_pregrasp"] > 0
    u = np.stack(np.meshgrid(np.linspace(0, 1, 21), np.linspace(0, 1, 21)), -1).reshape(-1, 2)
    q = model.decode_numpy(model.latent_low + u * (model.latent_high - model.latent_low))  # inside the box
    flexion = q[:, 1:] - LOWER[1:]
    assert flexion.max(axis=1).min() < 0.3, "no decoded posture is open enough to reach around an object"
    assert flexion.mean(axis=1).max() > 0.6, "no decoded posture is closed enough to hold one"


def test_pregrasp_postures_are_open_seeded_and_within_limits():
    from tog_synergy.pipeline import pregrasp_postures

    q = pregrasp_postures(50, 0.15, seed=3)
    assert q.shape == (50, 16) and (q >= LOWER - 1e-6).all() and (q <= UPPER + 1e-6).all()
    assert (q[:, 1:] - LOWER[1:]).max() <= 0.15 + 1e-6 and (UPPER[0] - q[:, 0]).max() <= 0.15 + 1e-6
    np.testing.assert_array_equal(q, pregrasp_postures(50, 0.15, seed=3))
