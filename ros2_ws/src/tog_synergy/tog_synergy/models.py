"""Synergy models behind one interface: latent point in, 16 RH8D finger joint targets out.

    model = load_synergy(path)            # or tog_synergy.artifacts.default_path("vae", 2)
    q = model.decode_numpy(z)             # (N, latent_dim) -> (N, 16) float32 rad, clamped
    q_t = model.decode_torch(z_tensor)    # the same numbers (within 1e-6) as a torch tensor
    z = model.encode(q)                   # (N, 16) -> (N, latent_dim) (VAE: posterior mean)
    model.latent_low, model.latent_high   # bounds the policy's [-1, 1] action maps onto
    model.sha256                          # of the artifact file: graphs and checkpoints pin it

Outputs follow tog_sim.constants.FINGER_JOINT_NAMES and are clamped to the joint limits.
A conditional VAE takes ``condition``: (N, condition_dim) one-hot over ``condition_names``
(or one name / index for every row). ``decode_numpy`` reuses internal buffers: it is not
thread-safe; give each thread its own model.

An artifact is one safetensors file: the weights, normalization statistics, latent bounds,
and a JSON metadata entry (kind, joint order, config, metrics, synthetic flag). Loading
never executes pickled code.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from tog_sim.constants import FINGER_JOINT_NAMES
from tog_sim.objects import OBJECT_NAMES

from .retarget import joint_limits

FORMAT_VERSION = 1
METADATA_KEY = "tog_synergy"
CONDITION_NAMES: tuple[str, ...] = OBJECT_NAMES + ("other",)
"""Conditions of the conditional VAE: the task objects, then every other object."""


def file_sha256(path: str | Path) -> str:
    """sha256 hex digest of a file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def condition_vectors(names_or_indices, n_rows: int, condition_names: tuple[str, ...] = CONDITION_NAMES) -> np.ndarray:
    """One-hot conditions (n_rows, len(condition_names)) from names, indices or one-hot rows.

    Object names outside ``condition_names`` map to 'other' when it is one of them.
    """
    dim = len(condition_names)
    if isinstance(names_or_indices, np.ndarray) and names_or_indices.ndim == 2:
        if names_or_indices.shape != (n_rows, dim):
            raise ValueError(f"condition must have shape ({n_rows}, {dim}), got {names_or_indices.shape}")
        return names_or_indices.astype(np.float32)
    values = [names_or_indices] * n_rows if isinstance(names_or_indices, (str, int, np.integer)) else list(names_or_indices)
    if len(values) != n_rows:
        raise ValueError(f"condition lists {len(values)} entries for {n_rows} latents")
    out = np.zeros((n_rows, dim), dtype=np.float32)
    for row, v in enumerate(values):
        if isinstance(v, str):
            if v not in condition_names:
                if "other" not in condition_names:
                    raise ValueError(f"unknown condition {v!r}; valid: {', '.join(condition_names)}")
                v = "other"
            index = condition_names.index(v)
        else:
            index = int(v)
            if not 0 <= index < dim:
                raise ValueError(f"condition index {index} out of range 0..{dim - 1}")
        out[row, index] = 1.0
    return out


class SynergyModel:
    """Common interface; see the module docstring. Subclasses: PCASynergy, VAESynergy."""

    kind: str = ""

    def __init__(self, latent_low: np.ndarray, latent_high: np.ndarray, metadata: dict | None = None,
                 condition_names: tuple[str, ...] = ()):
        self.latent_low = np.asarray(latent_low, dtype=np.float64)
        self.latent_high = np.asarray(latent_high, dtype=np.float64)
        self.latent_dim = int(self.latent_low.shape[0])
        self.condition_names = tuple(condition_names)
        self.condition_dim = len(self.condition_names)
        self.joint_names = FINGER_JOINT_NAMES
        self.metadata = dict(metadata or {})
        self.sha256 = ""
        self.path: Path | None = None
        low, high = joint_limits()
        self._q_low, self._q_high = low.astype(np.float32), high.astype(np.float32)

    # -- helpers shared by the subclasses ---------------------------------------------------
    def _latent(self, z) -> np.ndarray:
        z = np.asarray(z, dtype=np.float32)
        if z.ndim == 1:
            z = z[None]
        if z.ndim != 2 or z.shape[1] != self.latent_dim:
            raise ValueError(f"latent must have shape (N, {self.latent_dim}), got {np.shape(z)}")
        return z

    def _condition(self, condition, n: int) -> np.ndarray | None:
        if self.condition_dim == 0:
            if condition is not None:
                raise ValueError(f"this {self.kind} model is not conditional; pass no condition")
            return None
        if condition is None:
            raise ValueError(f"this model is conditional: pass condition (one of {', '.join(self.condition_names)})")
        return condition_vectors(condition, n, self.condition_names)

    def latent_from_action(self, action: np.ndarray) -> np.ndarray:
        """Map a policy action in [-1, 1]^latent_dim linearly onto [latent_low, latent_high]."""
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        return self.latent_low + (a + 1.0) * 0.5 * (self.latent_high - self.latent_low)

    # -- the interface ------------------------------------------------------------------------
    def decode_numpy(self, z, condition=None) -> np.ndarray:
        """Finger joint targets (N, 16) float32 rad, clamped to the joint limits."""
        raise NotImplementedError

    def decode_torch(self, z, condition=None):
        """decode_numpy as torch (float32, on z's device, differentiable up to the clamp)."""
        raise NotImplementedError

    def encode(self, q, condition=None) -> np.ndarray:
        """Latent codes (N, latent_dim) of finger postures (N, 16) rad."""
        raise NotImplementedError

    def tensors(self) -> dict[str, np.ndarray]:
        """The arrays saved in the artifact."""
        raise NotImplementedError

    def save(self, path: str | Path) -> str:
        """Write the artifact (safetensors + JSON metadata); return and remember its sha256."""
        from safetensors.numpy import save_file

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        header = {"format_version": FORMAT_VERSION, "kind": self.kind, "latent_dim": self.latent_dim,
                  "joint_names": list(self.joint_names), "condition_names": list(self.condition_names),
                  **self.metadata}
        tensors = {k: np.ascontiguousarray(v) for k, v in self.tensors().items()}
        tensors["latent_low"] = self.latent_low.astype(np.float64)
        tensors["latent_high"] = self.latent_high.astype(np.float64)
        save_file(tensors, str(path), metadata={METADATA_KEY: json.dumps(header, sort_keys=True)})
        self.sha256 = file_sha256(path)
        self.path = path
        return self.sha256


class PCASynergy(SynergyModel):
    """Eigengrasps: q = mean + z @ components, clamped (components are orthonormal rows)."""

    kind = "pca"

    def __init__(self, mean: np.ndarray, components: np.ndarray, latent_low, latent_high, metadata=None):
        super().__init__(latent_low, latent_high, metadata)
        self.mean = np.asarray(mean, dtype=np.float32)
        self.components = np.asarray(components, dtype=np.float32)

    def decode_numpy(self, z, condition=None) -> np.ndarray:
        self._condition(condition, 0)
        q = self._latent(z) @ self.components
        q += self.mean
        return np.clip(q, self._q_low, self._q_high, out=q)

    def decode_torch(self, z, condition=None):
        import torch

        self._condition(condition, 0)
        comp = torch.as_tensor(self.components, device=z.device)
        q = z.to(torch.float32) @ comp + torch.as_tensor(self.mean, device=z.device)
        return torch.clamp(q, torch.as_tensor(self._q_low, device=z.device), torch.as_tensor(self._q_high, device=z.device))

    def encode(self, q, condition=None) -> np.ndarray:
        self._condition(condition, 0)
        return ((np.asarray(q, dtype=np.float64) - self.mean) @ self.components.T.astype(np.float64))

    def tensors(self) -> dict[str, np.ndarray]:
        return {"pca.mean": self.mean, "pca.components": self.components}


class VAESynergy(SynergyModel):
    """MLP VAE (encoder -> Gaussian latent -> decoder) on normalized joint angles.

    Layers are stored as ``encoder.{i}.weight`` (out, in) / ``.bias`` and ``decoder.{i}...``
    (torch nn.Linear layout), ReLU between hidden layers; the encoder's last layer outputs the
    latent mean and log-variance. ``norm.mean`` / ``norm.std`` normalize the 16 joints.
    """

    kind = "vae"

    def __init__(self, encoder: list[tuple[np.ndarray, np.ndarray]], decoder: list[tuple[np.ndarray, np.ndarray]],
                 norm_mean: np.ndarray, norm_std: np.ndarray, latent_low, latent_high, metadata=None,
                 condition_names: tuple[str, ...] = ()):
        super().__init__(latent_low, latent_high, metadata, condition_names)
        self.encoder = [(np.asarray(w, np.float32), np.asarray(b, np.float32)) for w, b in encoder]
        self.decoder = [(np.asarray(w, np.float32), np.asarray(b, np.float32)) for w, b in decoder]
        self.norm_mean = np.asarray(norm_mean, np.float32)
        self.norm_std = np.asarray(norm_std, np.float32)
        # Decoder for the hot path: weights as (in, out), de-normalization folded into the last layer.
        self._dec = [(np.ascontiguousarray(w.T), b.copy()) for w, b in self.decoder]
        w_last, b_last = self._dec[-1]
        self._dec[-1] = (np.ascontiguousarray(w_last * self.norm_std), b_last * self.norm_std + self.norm_mean)
        if len(self._dec) < 2:
            raise ValueError("the VAE decoder needs at least one hidden layer")
        self._dec_latent = np.ascontiguousarray(self._dec[0][0][: self.latent_dim])
        self._dec_cond = np.ascontiguousarray(self._dec[0][0][self.latent_dim:])
        self._buffers: dict[int, list[np.ndarray]] = {}
        self._bias_cache: dict = {}
        self._torch_cache: dict = {}

    def _first_bias(self, condition, n: int) -> np.ndarray:
        """First decoder layer bias with the condition folded in: (out,) or (n, out)."""
        w_cond, b0 = self._dec_cond, self._dec[0][1]
        if self.condition_dim == 0:
            self._condition(condition, n)
            return b0
        if isinstance(condition, (str, int, np.integer)):
            key = condition if isinstance(condition, str) else int(condition)
            if key not in self._bias_cache:
                onehot = condition_vectors(condition, 1, self.condition_names)[0]
                self._bias_cache[key] = (b0 + onehot @ w_cond).astype(np.float32)
            return self._bias_cache[key]
        c = self._condition(condition, n)
        return (c @ w_cond + b0).astype(np.float32)

    def decode_numpy(self, z, condition=None) -> np.ndarray:
        z = self._latent(z)
        n = z.shape[0]
        bias0 = self._first_bias(condition, n)
        buffers = self._buffers.get(n)
        if buffers is None:
            buffers = [np.empty((n, w.shape[1]), np.float32) for w, _ in self._dec[:-1]]
            if len(self._buffers) > 8:
                self._buffers.clear()
            self._buffers[n] = buffers
        h = z
        for i, ((w, b), out) in enumerate(zip(self._dec[:-1], buffers)):
            np.dot(h, self._dec_latent if i == 0 else w, out=out)
            out += bias0 if i == 0 else b
            np.maximum(out, 0.0, out=out)
            h = out
        w, b = self._dec[-1]
        q = h @ w
        q += b
        return np.clip(q, self._q_low, self._q_high, out=q)

    def _torch_layers(self, device):
        import torch

        key = str(device)
        if key not in self._torch_cache:
            self._torch_cache[key] = (
                [(torch.as_tensor(w, device=device), torch.as_tensor(b, device=device)) for w, b in self._dec],
                torch.as_tensor(self._dec_latent, device=device), torch.as_tensor(self._dec_cond, device=device),
                torch.as_tensor(self._q_low, device=device), torch.as_tensor(self._q_high, device=device),
            )
        return self._torch_cache[key]

    def decode_torch(self, z, condition=None):
        import torch

        layers, w_latent, w_cond, low, high = self._torch_layers(z.device)
        h = z.to(torch.float32)
        if h.ndim != 2 or h.shape[1] != self.latent_dim:
            raise ValueError(f"latent must have shape (N, {self.latent_dim}), got {tuple(h.shape)}")
        bias0 = layers[0][1]
        if self.condition_dim:
            c = torch.as_tensor(self._condition(condition, h.shape[0]), device=z.device)
            bias0 = bias0 + c @ w_cond
        else:
            self._condition(condition, 0)
        for i, (w, b) in enumerate(layers[:-1]):
            h = torch.relu(h @ w_latent + bias0) if i == 0 else torch.relu(h @ w + b)
        w, b = layers[-1]
        return torch.clamp(h @ w + b, low, high)

    def encode(self, q, condition=None) -> np.ndarray:
        q = np.asarray(q, dtype=np.float32)
        h = (q - self.norm_mean) / self.norm_std
        c = self._condition(condition, h.shape[0])
        if c is not None:
            h = np.concatenate([h, c], axis=1)
        for w, b in self.encoder[:-1]:
            h = np.maximum(h @ w.T + b, 0.0)
        w, b = self.encoder[-1]
        return (h @ w.T + b)[:, : self.latent_dim].astype(np.float64)

    def tensors(self) -> dict[str, np.ndarray]:
        out = {"norm.mean": self.norm_mean, "norm.std": self.norm_std}
        for prefix, layers in (("encoder", self.encoder), ("decoder", self.decoder)):
            for i, (w, b) in enumerate(layers):
                out[f"{prefix}.{i}.weight"] = w
                out[f"{prefix}.{i}.bias"] = b
        return out


def _layers(tensors: dict[str, np.ndarray], prefix: str) -> list[tuple[np.ndarray, np.ndarray]]:
    layers = []
    while f"{prefix}.{len(layers)}.weight" in tensors:
        i = len(layers)
        layers.append((tensors[f"{prefix}.{i}.weight"], tensors[f"{prefix}.{i}.bias"]))
    return layers


def load_synergy(path: str | Path) -> SynergyModel:
    """Load a synergy artifact (safetensors; no pickled code is executed)."""
    from safetensors import safe_open
    from safetensors.numpy import load_file

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"synergy artifact {path} does not exist (build it with training.synergy_pipeline)")
    with safe_open(str(path), framework="numpy") as f:
        meta = f.metadata() or {}
    if METADATA_KEY not in meta:
        raise ValueError(f"{path}: not a tog_synergy artifact (no {METADATA_KEY!r} metadata)")
    header = json.loads(meta[METADATA_KEY])
    if header.get("format_version") != FORMAT_VERSION:
        raise ValueError(f"{path}: format_version {header.get('format_version')} != {FORMAT_VERSION}")
    if tuple(header["joint_names"]) != FINGER_JOINT_NAMES:
        raise ValueError(f"{path}: joint order {header['joint_names']} differs from FINGER_JOINT_NAMES")
    tensors = load_file(str(path))
    metadata = {k: v for k, v in header.items()
                if k not in ("format_version", "kind", "latent_dim", "joint_names", "condition_names")}
    low, high = tensors["latent_low"], tensors["latent_high"]
    if header["kind"] == "pca":
        model: SynergyModel = PCASynergy(tensors["pca.mean"], tensors["pca.components"], low, high, metadata)
    elif header["kind"] == "vae":
        model = VAESynergy(_layers(tensors, "encoder"), _layers(tensors, "decoder"), tensors["norm.mean"],
                           tensors["norm.std"], low, high, metadata, tuple(header["condition_names"]))
    else:
        raise ValueError(f"{path}: unknown synergy kind {header['kind']!r} (expected 'vae' or 'pca')")
    if model.latent_dim != header["latent_dim"]:
        raise ValueError(f"{path}: latent bounds have {model.latent_dim} dims, header says {header['latent_dim']}")
    model.sha256 = file_sha256(path)
    model.path = path
    return model
