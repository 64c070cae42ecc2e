"""Export a training checkpoint as a policy-only checkpoint directory (what the policy node loads).

    python -m training.export --checkpoint runs/<name>/best --out <policy dir>

Copies meta.json, the weights, the normalizer, the resolved configs and the evaluation report
(``evaluation/``) when there is one; leaves out ``training_state/`` (optimizer, RNG, env state).
The result is loaded once to check it.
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
    for folder in ("configs", "evaluation"):
        if (checkpoint / folder).is_dir():
            shutil.copytree(checkpoint / folder, tmp / folder)
    load_checkpoint(tmp)
    if out.exists():
        shutil.rmtree(out)
    tmp.rename(out)
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--checkpoint", required=True, help="training checkpoint directory")
    parser.add_argument("--out", required=True, help="policy directory to write")
    args = parser.parse_args(argv)
    out = export_policy(args.checkpoint, args.out)
    meta = read_meta(out)
    print(json.dumps({"policy": str(out), "training": meta.get("training", {}),
                      "evaluation": (out / "evaluation" / "evaluation.json").is_file()}))


if __name__ == "__main__":
    main()
