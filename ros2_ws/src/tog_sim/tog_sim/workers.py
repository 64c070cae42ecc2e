"""The env's worker threads: N envs in chunks, each chunk with its own OSC workspace.

mj_step releases the GIL, so plain threads step physics on every core. There are more chunks
than threads, handed out as threads free up: envs that are grasping cost more than envs in free
motion, so equal static halves would leave a core idle.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import numpy as np

CHUNKS_PER_THREAD = 4


class ChunkPool:
    """Runs ``fn(rows, workspace)`` over chunks of env rows on ``num_threads`` threads (inline for 1)."""

    def __init__(self, num_envs: int, num_threads: int, make_workspace: Callable[[], object]):
        self.num_threads = min(num_threads, num_envs)
        num_chunks = 1 if self.num_threads == 1 else min(num_envs, self.num_threads * CHUNKS_PER_THREAD)
        chunks = np.array_split(np.arange(num_envs), num_chunks)
        self.chunks = [(c, make_workspace()) for c in chunks if len(c)]
        """(env rows, that chunk's workspace) pairs."""
        self._pool = ThreadPoolExecutor(self.num_threads) if self.num_threads > 1 else None

    def run(self, fn: Callable[[np.ndarray, object], None]) -> None:
        """``fn`` over every chunk; returns when all are done (re-raising the first error)."""
        if self._pool is None:
            for rows, workspace in self.chunks:
                fn(rows, workspace)
        else:
            for future in [self._pool.submit(fn, rows, workspace) for rows, workspace in self.chunks]:
                future.result()

    def close(self, wait: bool = True) -> None:
        """Stop the threads (idempotent)."""
        if self._pool is not None:
            self._pool.shutdown(wait=wait)
            self._pool = None
