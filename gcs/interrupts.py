"""Ctrl-C (SIGINT) without tracebacks and without half-done work.

``gcs`` runs with Python's usual handler (KeyboardInterrupt, turned into one
line and exit 130 by :func:`gcs.cli.main`), except around the few renames that
put an output in place: :func:`deferred` holds an interrupt back until they
are done, so an interrupted run has either written a complete output or left
nothing.  :data:`COMPLETED` lists what was put in place, for the message.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from typing import Iterator

#: outputs (files or folders) completely written by this process, in order
COMPLETED: list[str] = []
#: SIGINT numbers received while :func:`on_sigint` was the handler (a library may swallow the exception)
RECEIVED: list[int] = []


def on_sigint(signum, frame) -> None:
    """The CLI's handler: remember the interrupt, then raise KeyboardInterrupt as Python's own handler does."""
    RECEIVED.append(signum)
    raise KeyboardInterrupt


def unraisable_hook(unraisable) -> None:
    """``sys.unraisablehook`` for the CLI: a Ctrl-C that landed in a ``__del__`` or a weakref callback.

    Python cannot raise there; it would print "Exception ignored in …" with a traceback and lose the
    interrupt.  Deliver the signal again instead, so KeyboardInterrupt is raised in ordinary code next.
    """
    if isinstance(unraisable.exc_value, KeyboardInterrupt) or unraisable.exc_type is KeyboardInterrupt:
        # raising here (raise_signal, interrupt_main) would be ignored again: signal from another thread,
        # so that the handler runs once this finaliser has returned
        threading.Timer(0.001, os.kill, (os.getpid(), signal.SIGINT)).start()
        return
    sys.__unraisablehook__(unraisable)


def was_interrupted(exc: BaseException | None = None) -> bool:
    """Ctrl-C was pressed, or ``exc`` comes from a KeyboardInterrupt (an import it broke raises ImportError)."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return bool(RECEIVED)


def interrupted_message() -> str:
    """The one line printed on Ctrl-C: what was written completely, or that nothing was."""
    if COMPLETED:
        return (f"gcs: interrupted after {', '.join(COMPLETED)} was completely written "
                "(it is complete and usable); nothing else was done")
    return "gcs: interrupted; nothing was written"


def early_handler(signum, frame) -> None:  # pragma: no cover - exercised in a subprocess
    """Handler set before any heavy import: nothing can have been written yet, so exit at once."""
    os.write(2, (interrupted_message() + "\n").encode())
    os._exit(130)


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """Hold SIGINT back inside the block; re-raise it as KeyboardInterrupt once the block is done."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: pending.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if pending and previous != signal.SIG_IGN:
        if callable(previous):
            previous(signal.SIGINT, sys._getframe())    # Python's own handler raises KeyboardInterrupt
        raise KeyboardInterrupt
