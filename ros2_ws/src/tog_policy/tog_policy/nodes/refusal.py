"""The grasp node's refusal: the graph or the checkpoint cannot be used (one line says why and what to do)."""

from __future__ import annotations


class SetupError(RuntimeError):
    """The graph or the checkpoint cannot be used; the message says why and what to do.
    ``exit_code``: the CLI's (1: the graph; 2: a bad argument, such as a checkpoint that does not load)."""

    def __init__(self, message: str, exit_code: int = 1):
        super().__init__(message)
        self.exit_code = exit_code
