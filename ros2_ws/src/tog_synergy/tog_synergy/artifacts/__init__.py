"""The committed default synergy artifacts and where they live.

Built by ``python -m training.synergy_pipeline --install`` from the synthetic human-grasp set
(seeded; rebuilding gives the same sha256). Files here:

- ``{kind}_d{latent_dim}.safetensors``: VAE and PCA synergy models, latent dims 1-5
  (``vae_cond_d2.safetensors``: the object-conditioned VAE) -> tog_synergy.models.load_synergy
- ``targets.json``: per object the use / handoff grasp targets (object frame, m)
  -> tog_synergy.targets.load_targets (tog_sim reads the JSON by path)
- ``retargeted_postures.npz``: the retargeted human postures per object and intent
  -> tog_synergy.postures.load_retargeted_postures
- ``report.json``: the metrics of these artifacts; ``manifest.json``: their sha256.
"""

from __future__ import annotations

from pathlib import Path

ARTIFACTS_DIR = Path(__file__).resolve().parent
TARGETS_FILE = "targets.json"
POSTURES_FILE = "retargeted_postures.npz"
REPORT_FILE = "report.json"
MANIFEST_FILE = "manifest.json"
KINDS = ("vae", "pca")


def artifact_name(kind: str, latent_dim: int, conditional: bool = False) -> str:
    """File name of a synergy artifact, e.g. 'vae_d2.safetensors' or 'vae_cond_d2.safetensors'."""
    if kind not in KINDS:
        raise ValueError(f"unknown synergy kind {kind!r}; valid kinds: {', '.join(KINDS)}")
    if conditional and kind != "vae":
        raise ValueError("only the VAE has a conditional variant")
    return f"{kind}{'_cond' if conditional else ''}_d{int(latent_dim)}.safetensors"


def default_path(kind: str, latent_dim: int, conditional: bool = False) -> Path:
    """Path of the committed default artifact of ``kind`` ('vae' | 'pca') and ``latent_dim``."""
    return ARTIFACTS_DIR / artifact_name(kind, latent_dim, conditional)


def default_targets_path() -> Path:
    """Path of the committed grasp targets (targets.json)."""
    return ARTIFACTS_DIR / TARGETS_FILE


def default_postures_path() -> Path:
    """Path of the committed retargeted human postures (retargeted_postures.npz)."""
    return ARTIFACTS_DIR / POSTURES_FILE
