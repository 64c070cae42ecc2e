"""The fingerprint of the grasp setup a policy was trained for: one function for trainer and node.

A checkpoint stores ``grasp_fingerprint(env_config, decoder, ...)``; the evaluation harness and
the policy node compute it for the setup they run and load with ``expected_fingerprint``, so a
policy never runs against another model, controller, timing, action scaling, targets or synergy
without an error that names the field (``tog_policy.checkpoint.FingerprintMismatch``).
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any


def _sha256_text(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


def _sha256_file(path: str) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def decoder_identity(decoder: Any, env_config: Any) -> tuple[str | None, str | None]:
    """(sha256, kind) of the synergy decoder; the env's named stand-in when no decoder was given."""
    mode = getattr(env_config, "hand_action_mode", "joint")
    if mode == "joint":
        return None, None
    if decoder is None or type(decoder).__name__ == "LinearStandInDecoder":
        dim = getattr(decoder, "latent_dim", getattr(env_config, "stand_in_latent_dim", None))
        return f"stand-in:LinearStandInDecoder:{dim}", "stand-in"
    return getattr(decoder, "sha256", None), getattr(decoder, "kind", type(decoder).__name__)


def grasp_fingerprint(env_config: Any, decoder: Any, observation_layout, action_layout) -> dict[str, Any]:
    """Flat dict: the sim's own fields (``tog_sim.graph.graph_fingerprint``: MJCF sha256, physics
    dt and substeps, control rate, episode length, OSC gains, action scales, targets) plus the hand
    action mode, the object-category switch, the synergy sha256 and the observation / action layout."""
    from tog_sim.graph import graph_fingerprint

    synergy_sha256, synergy_kind = decoder_identity(decoder, env_config)
    fp: dict[str, Any] = dict(graph_fingerprint(env_config))
    fp.update({
        "hand_action_mode": env_config.hand_action_mode,
        "observe_object_category": env_config.observe_object_category,
        "synergy_sha256": synergy_sha256,
        "synergy_kind": synergy_kind,
        "observation_layout": [[n, s.start, s.stop] for n, s in observation_layout],
        "action_layout": [[n, s.start, s.stop] for n, s in action_layout],
    })
    return fp
