"""``python -m gcs`` and the ``gcs`` console script: the single entry point.

The SIGINT handler is set before anything heavy is imported, so Ctrl-C at any
moment gives one line and exit 130, never a traceback.
"""

import os
import signal
import sys

from .interrupts import early_handler

signal.signal(signal.SIGINT, early_handler)

from .cli import main  # noqa: E402


def console() -> None:
    """Run the command line and exit with its code (the ``gcs`` console script)."""
    code = main()
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # done: a late Ctrl-C changes nothing
    if code == 130:
        # an interrupt that passed through C code run by PyRun_String (pybind11 imports) makes Python kill
        # itself with SIGINT at exit, whatever we return: leave at once, with our own code
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":
    console()
