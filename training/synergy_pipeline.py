"""CLI of the synergy pipeline (tog_synergy.pipeline): data, retargeting, targets, VAE and PCA, report.

    python -m training.synergy_pipeline --config ros2_ws/src/tog_synergy/tog_synergy/config/pipeline.yaml \
        --out runs/synergy [--install] [--set vae.epochs=50 ...]

``--install`` copies the artifacts into tog_synergy/artifacts/ (the defaults the project
loads) and the figures and report into docs/synergy/.

Progress: each pipeline stage's message advances a bar with ETA on stderr (``training.progress``;
plain lines when stderr is not a terminal). The stages are counted from the config (data, one per
fitted model, install, done); they are unequal in length (a VAE fit dominates), so the ETA is rough.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import yaml


def _ensure_paths() -> None:
    repo = Path(__file__).resolve().parents[1]
    for pkg in ("tog_sim", "tog_synergy"):
        path = str(repo / "ros2_ws" / "src" / pkg)
        if path not in sys.path:
            sys.path.insert(0, path)


def _parse_set(items: list[str]) -> dict:
    """'a.b=1' items -> nested dict with YAML-parsed values."""
    changes: dict = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise SystemExit(f"--set expects key=value, got {item!r}")
        node = changes
        parts = key.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = yaml.safe_load(value)
    return changes


def main(argv: list[str] | None = None) -> int:
    _ensure_paths()
    from tog_sim.config import ConfigError, load_config, override
    from tog_synergy.config import DEFAULT_PIPELINE_CONFIG, PipelineConfig
    from tog_synergy.pipeline import run_pipeline

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", type=Path, default=DEFAULT_PIPELINE_CONFIG, help="pipeline YAML")
    parser.add_argument("--out", type=Path, required=True, help="output directory (dataset, artifacts, figures)")
    parser.add_argument("--install", action="store_true", help="copy results to the package defaults and docs/")
    parser.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE", help="override config fields")
    args = parser.parse_args(argv)
    try:
        cfg = load_config(PipelineConfig, args.config)
        if args.set:
            cfg = override(cfg, _parse_set(args.set))
    except ConfigError as exc:
        print(f"config error: {exc}", file=sys.stderr)
        return 2
    from training.progress import ProgressBar

    stages = (1 if cfg.data_source == "synthetic" else 0) + 1 + 2 * len(cfg.latent_dims) \
        + len(cfg.conditional_latent_dims) + (1 if args.install else 0) + 1
    bar = ProgressBar(stages, "synergy", stream=sys.stderr, unit="stages")
    done = 0

    def log(message: str) -> None:
        nonlocal done
        done = min(stages, done + 1)
        bar.update(done, detail=message)

    try:
        run_pipeline(cfg, args.out, install=args.install, log=log)
    finally:
        bar.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
