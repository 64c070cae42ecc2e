"""Decode benchmark: 4096 latents through the default synergy models, numpy vs torch (same run).

    .venv/bin/python benchmarks/bench_decode.py [--batch 4096] [--repeats 200] [--threads 1]

Prints the median time per batched decode (ms) for each model and the ratio torch / numpy.
A benchmark, not a test: it never fails on timing. OpenBLAS runs single-threaded here unless
OPENBLAS_NUM_THREADS is set: on the shared 2-core machine two BLAS threads next to a busy
core make the median jump from about 0.6 ms to 7-12 ms (measured), so the trainer's hot path
should run with OPENBLAS_NUM_THREADS=1 as well.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy is imported

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
for pkg in ("tog_sim", "tog_synergy"):
    sys.path.insert(0, str(REPO / "ros2_ws" / "src" / pkg))


def median_ms(fn, repeats: int) -> float:
    for _ in range(10):
        fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1e3 * float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--batch", type=int, default=4096)
    parser.add_argument("--repeats", type=int, default=200)
    parser.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    args = parser.parse_args()

    import torch

    from tog_synergy.artifacts import default_path
    from tog_synergy.models import load_synergy

    torch.set_num_threads(args.threads)
    rng = np.random.default_rng(0)
    print(f"batched decode of {args.batch} latents, median of {args.repeats} repeats, torch threads {args.threads}, "
          f"OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}")
    for kind, dim, cond in (("vae", 2, False), ("vae", 5, False), ("pca", 2, False), ("vae", 2, True)):
        model = load_synergy(default_path(kind, dim, conditional=cond))
        z = (model.latent_low + rng.uniform(size=(args.batch, dim)) * (model.latent_high - model.latent_low))
        z = z.astype(np.float32)
        condition = "hammer" if cond else None
        zt = torch.as_tensor(z)
        t_np = median_ms(lambda: model.decode_numpy(z, condition), args.repeats)  # noqa: B023
        with torch.no_grad():
            t_torch = median_ms(lambda: model.decode_torch(zt, condition), args.repeats)  # noqa: B023
            diff = float(np.abs(model.decode_torch(zt, condition).numpy() - model.decode_numpy(z, condition)).max())
        name = f"{kind}{'_cond' if cond else ''}_d{dim}"
        print(f"{name:12s} numpy {t_np:7.3f} ms   torch {t_torch:7.3f} ms   torch/numpy {t_torch / t_np:5.2f}x"
              f"   max |numpy - torch| {diff:.1e} rad")


if __name__ == "__main__":
    main()
