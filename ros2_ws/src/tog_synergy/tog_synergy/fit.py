"""Fitting the synergy models: PCA by SVD, the VAE by the ELBO with a cyclical KL weight.

VAE (after Dimou et al., "Learning Conditional Postural Synergies for Dexterous Hands",
ICRA 2021): loss = sum over joints of the squared error of normalized joints + beta * KL(q(z|x)
|| N(0, I)), beta following the cyclical schedule of Fu et al. (NAACL 2019): ``beta_cycles``
cycles, each ramping linearly from 0 to ``beta_max`` over its first half and holding, then a
final ``final_beta_fraction`` of training at ``beta_max``. Deterministic for a seed with a
fixed torch thread count.
"""

from __future__ import annotations

import numpy as np

from .config import PCAConfig, VAEConfig
from .models import CONDITION_NAMES, PCASynergy, VAESynergy


def _bounds(codes: np.ndarray, quantile: float, margin: float) -> tuple[np.ndarray, np.ndarray]:
    low = np.quantile(codes, quantile, axis=0)
    high = np.quantile(codes, 1.0 - quantile, axis=0)
    pad = margin * (high - low)
    return low - pad, high + pad


def fit_pca(postures: np.ndarray, latent_dim: int, cfg: PCAConfig | None = None, metadata: dict | None = None) -> PCASynergy:
    """Eigengrasps of postures (N, 16) rad: the top ``latent_dim`` principal directions."""
    cfg = cfg or PCAConfig()
    q = np.asarray(postures, dtype=np.float64)
    mean = q.mean(axis=0)
    _, s, vt = np.linalg.svd(q - mean, full_matrices=False)
    components = vt[:latent_dim]
    signs = np.sign(components[np.arange(latent_dim), np.argmax(np.abs(components), axis=1)])
    components *= signs[:, None]  # deterministic sign: the largest entry of each component positive
    scores = (q - mean) @ components.T
    low, high = _bounds(scores, cfg.latent_bound_quantile, cfg.latent_bound_margin)
    explained = (s[:latent_dim] ** 2).sum() / (s**2).sum()
    meta = {"explained_variance": round(float(explained), 6), **(metadata or {})}
    return PCASynergy(mean, components, low, high, meta)


def beta_schedule(step: int, total_steps: int, cfg: VAEConfig) -> float:
    """KL weight at ``step`` of ``total_steps`` (cyclical, then constant at beta_max)."""
    cyclic_steps = int(total_steps * (1.0 - cfg.final_beta_fraction))
    if step >= cyclic_steps or cfg.beta_cycles < 1:
        return cfg.beta_max
    period = cyclic_steps / cfg.beta_cycles
    phase = (step % period) / period
    return cfg.beta_max * min(1.0, phase / 0.5)


def train_vae(postures: np.ndarray, latent_dim: int, cfg: VAEConfig | None = None, conditions: np.ndarray | None = None,
              metadata: dict | None = None, threads: int = 1) -> tuple[VAESynergy, dict]:
    """Train a VAE on postures (N, 16) rad (conditions: (N, len(CONDITION_NAMES)) one-hot).

    Returns the model and its training history (loss terms at the end of each tenth of training).
    """
    import torch
    from torch import nn

    cfg = cfg or VAEConfig()
    if cfg.conditional and conditions is None:
        raise ValueError("cfg.conditional is set: pass conditions (one-hot over CONDITION_NAMES)")
    torch.set_num_threads(threads)
    torch.manual_seed(cfg.seed)
    q = np.asarray(postures, dtype=np.float32)
    mean = q.mean(axis=0)
    std = np.maximum(q.std(axis=0), 1e-3).astype(np.float32)
    x = torch.as_tensor((q - mean) / std)
    c = torch.as_tensor(np.asarray(conditions, np.float32)) if cfg.conditional else None
    cdim = c.shape[1] if c is not None else 0
    n_joints = x.shape[1]

    def mlp(sizes: list[int]) -> nn.Sequential:
        layers: list[nn.Module] = []
        for i in range(len(sizes) - 1):
            layers.append(nn.Linear(sizes[i], sizes[i + 1]))
            if i < len(sizes) - 2:
                layers.append(nn.ReLU())
        return nn.Sequential(*layers)

    encoder = mlp([n_joints + cdim, *cfg.encoder_hidden, 2 * latent_dim])
    decoder = mlp([latent_dim + cdim, *cfg.decoder_hidden, n_joints])
    params = list(encoder.parameters()) + list(decoder.parameters())
    optim = torch.optim.Adam(params, lr=cfg.learning_rate)
    n = x.shape[0]
    steps_per_epoch = (n + cfg.batch_size - 1) // cfg.batch_size
    total = cfg.epochs * steps_per_epoch
    sched = torch.optim.lr_scheduler.LambdaLR(
        optim, lambda s: 0.05 + 0.95 * 0.5 * (1 + np.cos(np.pi * min(s, total) / total)))
    gen = torch.Generator().manual_seed(cfg.seed)
    history = []
    step = 0
    for epoch in range(cfg.epochs):
        perm = torch.randperm(n, generator=gen)
        for i in range(steps_per_epoch):
            idx = perm[i * cfg.batch_size:(i + 1) * cfg.batch_size]
            xb = x[idx]
            enc_in = xb if c is None else torch.cat([xb, c[idx]], 1)
            stats = encoder(enc_in)
            mu, logvar = stats[:, :latent_dim], stats[:, latent_dim:].clamp(-10.0, 5.0)
            z = mu + torch.randn(mu.shape, generator=gen) * torch.exp(0.5 * logvar)
            dec_in = z if c is None else torch.cat([z, c[idx]], 1)
            recon = ((decoder(dec_in) - xb) ** 2).sum(1).mean()
            kl = (-0.5 * (1 + logvar - mu**2 - logvar.exp()).sum(1)).mean()
            beta = beta_schedule(step, total, cfg)
            loss = recon + beta * kl
            optim.zero_grad()
            loss.backward()
            optim.step()
            sched.step()
            step += 1
        if (epoch + 1) % max(1, cfg.epochs // 10) == 0:
            history.append({"epoch": epoch + 1, "recon": round(float(recon.detach()), 5), "kl": round(float(kl.detach()), 5),
                            "beta": round(beta, 6)})

    def export(seq: nn.Sequential) -> list[tuple[np.ndarray, np.ndarray]]:
        return [(m.weight.detach().numpy().copy(), m.bias.detach().numpy().copy())
                for m in seq if isinstance(m, nn.Linear)]

    names = CONDITION_NAMES if cfg.conditional else ()
    model = VAESynergy(export(encoder), export(decoder), mean, std, np.zeros(latent_dim), np.zeros(latent_dim),
                       metadata, names)
    codes = model.encode(q, conditions if cfg.conditional else None)
    model.latent_low, model.latent_high = _bounds(codes, cfg.latent_bound_quantile, cfg.latent_bound_margin)
    return model, {"history": history}
