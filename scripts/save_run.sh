#!/bin/bash
# save_run.sh RUN_DIR DEST: copy the resumable part of a training run (metrics.csv, train.yaml,
# segments.jsonl, pretrain.json, the latest checkpoints/iter_*, best/) into DEST, replacing it; for
# keeping a run that spans sessions under training/runs_saved/ (the resume: cp -r DEST runs/.../RUN,
# then python -m training.train ... --resume).
set -e
[ $# -eq 2 ] || { echo "usage: $0 RUN_DIR DEST" >&2; exit 2; }
RUN=$1; DEST=$2
[ -f "$RUN/train.yaml" ] || { echo "$RUN: no train.yaml, not a run directory" >&2; exit 2; }
[ "$(realpath -m "$RUN")" != "$(realpath -m "$DEST")" ] || { echo "DEST is RUN_DIR: refusing to replace the run itself" >&2; exit 2; }
rm -rf "$DEST"; mkdir -p "$DEST/checkpoints"
for f in metrics.csv train.yaml segments.jsonl pretrain.json; do [ -f "$RUN/$f" ] && cp "$RUN/$f" "$DEST/"; done
latest=$(ls -d "$RUN"/checkpoints/iter_* | sort | tail -1)
cp -r "$latest" "$DEST/checkpoints/"
[ -d "$RUN/best" ] && cp -r "$RUN/best" "$DEST/"
du -sh "$DEST"
