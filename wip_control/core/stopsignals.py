"""Installing a signal handler while the signal may arrive (pure Python, no rclpy)."""

from __future__ import annotations

import signal
from typing import Any


def set_signal_handler(sig: int, handler: Any, attempts: int = 5) -> None:
    """``signal.signal(sig, handler)``, robust to a signal that arrives meanwhile.

    CPython checks for pending signals before it changes a handler; a SIGINT that was caught at
    the C level while the Python handler became ``SIG_IGN`` (the second of a doubled Ctrl-C)
    then raises ``OSError: Signal 2 ignored due to race condition`` and the handler is not
    changed. The check clears the pending flag, so trying again sets it.
    """
    for attempt in range(attempts):
        try:
            signal.signal(sig, handler)
            return
        except OSError:
            if attempt == attempts - 1:
                raise
