"""Export a training checkpoint as a policy-only checkpoint directory (what the policy node loads).

    python -m training.export --checkpoint runs/<name>/best --out <policy dir> [--evaluate 6000]

Copies meta.json, the weights, the normalizer, the resolved configs and the evaluation report
(``evaluation/``: evaluation.json and its plots; the per-trial ``trials.npz`` stays with the
run) when there is one; leaves out ``training_state/`` (optimizer, RNG, env state).
``--evaluate N`` first runs the evaluation harness (N trials, evaluation seeds) on the
checkpoint unless it already carries an N-trial report. The result is loaded once to check it.
``make ship`` runs this for the shipped policy.
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

from tog_policy.checkpoint import META_FILE, MODEL_FILE, NORMALIZER_FILE, load_checkpoint, read_meta


def export_policy(checkpoint: str | Path, out: str | Path) -> Path:
    """Copy the policy part of ``checkpoint`` into ``out`` (replaced if it exists); returns ``out``."""
    checkpoint, out = Path(checkpoint), Path(out)
    read_meta(checkpoint)
    tmp = out.with_name(f".tmp-{out.name}")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    for name in (META_FILE, MODEL_FILE, NORMALIZER_FILE):
        shutil.copy2(checkpoint / name, tmp / name)
    if (checkpoint / "configs").is_dir():
        shutil.copytree(checkpoint / "configs", tmp / "configs")
    if (checkpoint / "evaluation").is_dir():
        shutil.copytree(checkpoint / "evaluation", tmp / "evaluation", ignore=shutil.ignore_patterns("trials.npz"))
    load_checkpoint(tmp)
    if out.exists():
        shutil.rmtree(out)
    tmp.rename(out)
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--checkpoint", required=True, help="training checkpoint directory")
    parser.add_argument("--out", required=True, help="policy directory to write")
    parser.add_argument("--evaluate", type=int, default=0, metavar="TRIALS",
                        help="evaluate the checkpoint first with this many trials (0: copy what is there)")
    parser.add_argument("--seed", type=int, default=0, help="evaluation seed for --evaluate")
    args = parser.parse_args(argv)
    if args.evaluate:
        report = Path(args.checkpoint) / "evaluation" / "evaluation.json"
        done = report.is_file() and json.loads(report.read_text()).get("trials") == args.evaluate \
            and json.loads(report.read_text()).get("seed") == args.seed
        if not done:
            from training.evaluate import evaluate_checkpoint

            evaluate_checkpoint(args.checkpoint, args.evaluate, args.seed, 200, progress=True)
    out = export_policy(args.checkpoint, args.out)
    meta = read_meta(out)
    print(json.dumps({"policy": str(out), "training": meta.get("training", {}),
                      "evaluation": (out / "evaluation" / "evaluation.json").is_file()}))


if __name__ == "__main__":
    main()
