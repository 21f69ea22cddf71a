"""Errors the framework raises on purpose.

Every error that reaches the command line is one of these: the CLI prints its message on
one line and exits non-zero, without a traceback. Messages name the field and say what is
expected, e.g. ``plant.B: expected full column rank (rank 0 < 1 columns)``.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator


class CodesignError(Exception):
    """Base class: a problem the user can fix, reported in one line."""


class ConfigError(CodesignError, ValueError):
    """Bad input: a study field, an override, a controller parameter, a matrix."""

    def __init__(self, field: str, expected: str) -> None:
        self.field = field
        self.expected = expected
        super().__init__(f"{field}: {expected}")


class DesignError(CodesignError):
    """An offline design (the Lemma 1 LMI) is infeasible or not accurate enough to trust."""


class SolverError(CodesignError):
    """A per-step solver is unknown, or cannot take what a formulation asks of it."""


class Terminated(KeyboardInterrupt):
    """SIGTERM, turned into an exception so that ``finally`` blocks run (workers are stopped,
    temporary folders removed) as for Ctrl-C; the CLI exits 143 with one line."""


@contextlib.contextmanager
def terminate_as_exception() -> Iterator[None]:
    """Within the block (main thread only), SIGTERM raises :class:`Terminated`.

    Returns
    -------
    Iterator of None
        A context manager; the previous handler is restored on exit.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: object) -> None:
        raise Terminated

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
