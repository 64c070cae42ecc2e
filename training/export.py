"""Export a training checkpoint as a policy-only checkpoint directory (what the policy node loads),
or re-seal a checkpoint whose files carry no recorded sha256.

    python -m training.export --checkpoint runs/<name>/best --out <policy dir> [--evaluate 6000]
    python -m training.export --reseal <checkpoint dir>

Export copies meta.json, the weights, the normalizer, the resolved configs and the evaluation
report (``evaluation/``: evaluation.json and its plots; the per-trial ``trials.npz`` stays with
the run) when there is one; leaves out ``training_state/`` (optimizer, RNG, env state). The
source's files must match the sha256 its meta.json recorded; the copy's meta.json records the
sha256 of the files it holds. ``--evaluate N`` first runs the evaluation harness (N trials,
evaluation seeds) on the checkpoint unless it already carries an N-trial report. The result is
loaded once to check it. ``make ship`` runs this for the shipped policy.

``--reseal DIR`` records in DIR's meta.json the sha256 of every tensor file as it is now (the
weights, the normalizer and each training_state/ file; in a ``training.library_ppo`` checkpoint,
its trainer.json records every other file): for a checkpoint written before those hashes were
recorded, or whose files were replaced on purpose. It vouches for the files, so run
it only on a checkpoint known to be intact; it is checked by loading the policy afterwards (and
the old meta.json is put back if that fails).

A checkpoint that cannot be exported or re-sealed is one line on stderr naming the file, exit 2.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

from tog_policy.checkpoint import (
    META_FILE,
    MODEL_FILE,
    NORMALIZER_FILE,
    CheckpointError,
    load_checkpoint,
    one_line,
    read_meta,
    seal,
    verify_files,
)
from tog_sim.config import ConfigError


def export_policy(checkpoint: str | Path, out: str | Path) -> Path:
    """Copy the policy part of ``checkpoint`` into ``out`` (replaced if it exists); returns ``out``."""
    checkpoint, out = Path(checkpoint), Path(out)
    verify_files(checkpoint, read_meta(checkpoint))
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
    seal(tmp, [MODEL_FILE, NORMALIZER_FILE])  # the copy holds no training_state/ to vouch for
    load_checkpoint(tmp)
    if out.exists():
        shutil.rmtree(out)
    tmp.rename(out)
    return out


def reseal(checkpoint: str | Path) -> dict[str, str]:
    """Record the sha256 of ``checkpoint``'s tensor files as they are (see the module docstring);
    returns them. The policy is loaded after; if it does not load, the old meta.json is restored."""
    checkpoint = Path(checkpoint)
    if not (checkpoint / META_FILE).is_file() and (checkpoint / "trainer.json").is_file():
        from training.library_ppo import read_library_checkpoint, seal_library_checkpoint

        hashes = seal_library_checkpoint(checkpoint)  # a library run's checkpoint: its trainer.json records them
        read_library_checkpoint(checkpoint)
        return hashes
    read_meta(checkpoint)
    before = (checkpoint / META_FILE).read_bytes()
    hashes = seal(checkpoint)
    try:
        load_checkpoint(checkpoint)
    except CheckpointError:
        (checkpoint / META_FILE).write_bytes(before)
        raise
    return hashes


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    what = parser.add_mutually_exclusive_group(required=True)
    what.add_argument("--checkpoint", help="training checkpoint directory to export (with --out)")
    what.add_argument("--reseal", metavar="DIR", help="record the sha256 of DIR's files as they are")
    parser.add_argument("--out", help="policy directory to write")
    parser.add_argument("--evaluate", type=int, default=0, metavar="TRIALS",
                        help="evaluate the checkpoint first with this many trials (0: copy what is there)")
    parser.add_argument("--seed", type=int, default=0, help="evaluation seed for --evaluate")
    args = parser.parse_args(argv)
    if args.checkpoint and not args.out:
        parser.error("--checkpoint needs --out (the policy directory to write)")
    try:
        if args.reseal:
            print(json.dumps({"resealed": args.reseal, "sha256": reseal(args.reseal)}))
            return
        if args.evaluate:
            report = Path(args.checkpoint) / "evaluation" / "evaluation.json"
            done = report.is_file() and json.loads(report.read_text()).get("trials") == args.evaluate \
                and json.loads(report.read_text()).get("seed") == args.seed
            if not done:
                from training.evaluate import evaluate_checkpoint

                evaluate_checkpoint(args.checkpoint, args.evaluate, args.seed, 200, progress=True)
        out = export_policy(args.checkpoint, args.out)
    except (CheckpointError, ConfigError) as exc:
        print(f"export: error: {one_line(exc)}", file=sys.stderr)
        raise SystemExit(2) from None
    meta = read_meta(out)
    print(json.dumps({"policy": str(out), "training": meta.get("training", {}),
                      "evaluation": (out / "evaluation" / "evaluation.json").is_file()}))


if __name__ == "__main__":
    main()
