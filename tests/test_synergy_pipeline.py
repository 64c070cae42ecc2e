"""The synergy pipeline end to end on a tiny config: outputs, synthetic labelling, bit-for-bit rebuild."""

import json

import pytest

from tog_sim.config import ConfigError, load_config, override
from tog_synergy.config import DEFAULT_PIPELINE_CONFIG, PipelineConfig
from tog_synergy.models import load_synergy
from tog_synergy.pipeline import run_pipeline

TINY = {
    "generator": {"n_participants": 5, "include_diversity_shapes": False, "left_handed_participants": [2]},
    "vae": {"epochs": 4, "encoder_hidden": [32], "decoder_hidden": [16, 16]},
    "latent_dims": [1, 2],
    "smoothness_grid_points": 4,
}


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    cfg = override(load_config(PipelineConfig, DEFAULT_PIPELINE_CONFIG), TINY)
    a = run_pipeline(cfg, tmp_path_factory.mktemp("a"), log=lambda *_: None)
    out_b = tmp_path_factory.mktemp("b")
    b = run_pipeline(cfg, out_b, log=lambda *_: None)
    return a, b, out_b


def test_rebuild_gives_identical_sha256(two_runs):
    a, b, _ = two_runs
    assert a["manifest"] == b["manifest"]
    assert {"targets.json", "retargeted_postures.npz", "report.json", "vae_d2.safetensors", "pca_d1.safetensors",
            "vae_cond_d2.safetensors"} <= set(a["manifest"])


def test_outputs_say_synthetic_and_load(two_runs):
    _, _, out = two_runs
    report = json.loads((out / "artifacts" / "report.json").read_text())
    assert report["synthetic"] is True and "SYNTHETIC" in report["note"]
    assert set(report["vae_vs_pca"]["heldout_rmse_by_dim"]["vae"]) == {"1", "2"}
    assert json.loads((out / "artifacts" / "targets.json").read_text())["synthetic"] is True
    model = load_synergy(out / "artifacts" / "vae_d2.safetensors")
    assert model.metadata["synthetic"] is True and "SYNTHETIC" in model.metadata["data_note"]
    for fig in ("latent_grid_vae_d2.png", "latent_grid_pca_d2.png", "grasp_targets.png", "rmse_by_dim.png"):
        assert (out / "figures" / fig).stat().st_size > 1000
    assert json.loads((out / "timing.json").read_text())["total_s"] > 0


def test_committed_config_loads_and_rejects_unknown_keys():
    cfg = load_config(PipelineConfig, DEFAULT_PIPELINE_CONFIG)
    assert cfg.latent_dims == (1, 2, 3, 4, 5) and cfg.data_source == "synthetic"
    with pytest.raises(ConfigError, match="valid keys"):
        override(cfg, {"vae": {"epoch": 3}})
