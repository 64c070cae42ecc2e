"""Hand commands: the synergy decoder interface and a clearly named stand-in.

A synergy decoder (provided by tog_synergy: PCA eigengrasps or the VAE) is any object with

    latent_dim: int
    latent_low: np.ndarray   (latent_dim,)  lower end of the latent box the policy acts in
    latent_high: np.ndarray  (latent_dim,)  upper end
    decode_numpy(z: (N, latent_dim) float) -> (N, 16) finger joint targets (rad),
                                              in constants.FINGER_JOINT_NAMES order

The env maps a policy action a in [-1, 1]^latent_dim to z = low + (a + 1) / 2 (high - low).
Until the synergy pipeline delivers, ``LinearStandInDecoder`` stands in: it is NOT a learned
synergy, only a straight-line interpolation between an open hand and a power grasp.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from .constants import FINGER_JOINT_NAMES, FINGER_JOINTS

OPEN_HAND_RAD = np.array([0.785] + [0.0] * 3 + [0.0] * 12)
"""Open hand: thumb opposed (abduction at its upper limit), every flexion joint at 0 rad."""

POWER_GRASP_RAD = np.array([0.785, 0.8, 1.2, 0.4] + [1.3, 1.3, 0.9] * 4)
"""A power grasp that closes around a 26-40 mm handle lying under the palm site (rad)."""

FINGER_LOWER_RAD = np.array([j.lower_rad for j in FINGER_JOINTS])
FINGER_UPPER_RAD = np.array([j.upper_rad for j in FINGER_JOINTS])
_THUMB = np.array([n.startswith("rh8d_thumb") for n in FINGER_JOINT_NAMES])


@runtime_checkable
class SynergyDecoder(Protocol):
    """What the env needs from a synergy model (see the module docstring)."""

    latent_dim: int
    latent_low: np.ndarray
    latent_high: np.ndarray

    def decode_numpy(self, z: np.ndarray) -> np.ndarray: ...


class LinearStandInDecoder:
    """Stand-in decoder, not a learned synergy: open-to-power-grasp linear interpolation.

    latent_dim 1: z[0] in [0, 1] closes the whole hand. latent_dim 2: z[0] closes the four
    fingers, z[1] the thumb. Larger latent_dim: the extra dimensions are ignored.
    """

    def __init__(self, latent_dim: int = 2):
        if latent_dim < 1:
            raise ValueError(f"latent_dim must be >= 1, got {latent_dim}")
        self.latent_dim = latent_dim
        self.latent_low = np.zeros(latent_dim)
        self.latent_high = np.ones(latent_dim)

    def decode_numpy(self, z: np.ndarray) -> np.ndarray:
        """Finger joint targets (N, 16) in rad for latent points (N, latent_dim)."""
        z = np.clip(np.asarray(z, dtype=float).reshape(-1, self.latent_dim), 0.0, 1.0)
        fingers = z[:, :1]
        thumb = z[:, 1:2] if self.latent_dim >= 2 else fingers
        closure = np.where(_THUMB[None, :], thumb, fingers)
        return OPEN_HAND_RAD + closure * (POWER_GRASP_RAD - OPEN_HAND_RAD)


def check_decoder(decoder: object) -> None:
    """Raise TypeError/ValueError saying what is missing if ``decoder`` breaks the interface."""
    for attr in ("latent_dim", "latent_low", "latent_high", "decode_numpy"):
        if not hasattr(decoder, attr):
            raise TypeError(f"decoder {type(decoder).__name__} lacks {attr!r}; see tog_sim.decoders")
    low, high = np.asarray(decoder.latent_low), np.asarray(decoder.latent_high)
    if low.shape != (decoder.latent_dim,) or high.shape != (decoder.latent_dim,):
        raise ValueError(f"latent_low/high must have shape ({decoder.latent_dim},), got {low.shape}, {high.shape}")
    out = np.asarray(decoder.decode_numpy(np.tile((low + high) / 2, (2, 1))))
    if out.shape != (2, len(FINGER_JOINT_NAMES)):
        raise ValueError(f"decode_numpy must return (N, {len(FINGER_JOINT_NAMES)}), got {out.shape}")


def finger_targets_from_latent(decoder: SynergyDecoder, latent: np.ndarray) -> np.ndarray:
    """Finger joint targets (N, 16) rad for latents (N, latent_dim): decode, non-finite
    outputs replaced by the open hand, clipped to the joint limits.

    The env (trainer) and the ROS decoder node both call this, on the float32 latent the graph
    carries, so they command bit-identical targets.
    """
    z = np.asarray(latent, dtype=float)
    targets = np.asarray(decoder.decode_numpy(z), dtype=float)
    targets = np.where(np.isfinite(targets), targets, OPEN_HAND_RAD)
    return np.clip(targets, FINGER_LOWER_RAD, FINGER_UPPER_RAD)
