"""``ros2 run tog_sim bag_reindex BAG [BAG ...]``: rebuild episode bags whose writer died.

A recording killed mid-episode leaves a bag without ``metadata.yaml`` or an MCAP summary
(its chunks reached the disk at least once a second). This rewrites every message that did
into a closed bag of the same name, which rosbags, mcap, ``bag_summary`` and ``replay`` read
(custom data from the bag's ``episode.json``, plus ``recovered_by: bag_reindex``); the damaged
file stays beside it as ``<name>.mcap.unindexed``. Prints one JSON report per bag; exit 1 if any
bag could not be rebuilt (the reason on stderr), 0 otherwise.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from tog_sim.bags import BagError, reindex
from tog_sim.topics import INTENTION, TF_STATIC


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ros2 run tog_sim bag_reindex", description=__doc__.splitlines()[0])
    parser.add_argument("bags", nargs="+", type=Path, help="episode bag directories")
    args = parser.parse_args(argv)
    failed = 0
    for bag in args.bags:
        if not bag.exists():
            print(f"bag_reindex: {bag}: does not exist", file=sys.stderr)
            failed += 1
            continue
        try:
            report = reindex(bag, transient_local=(INTENTION, TF_STATIC))
        except (BagError, OSError) as exc:
            print(f"bag_reindex: {bag}: {exc}", file=sys.stderr)
            failed += 1
            continue
        print(json.dumps(report), flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
