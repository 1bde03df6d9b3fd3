"""Waiting for a state that other threads bring about (CAN stacks, drive emulators)."""
from __future__ import annotations

import threading
import time
from collections.abc import Callable

__all__ = ["wait_until"]


def wait_until(condition: threading.Condition, predicate: Callable[[], bool], timeout: float,
               recheck: float = 0.05) -> bool:
    """Wait on ``condition`` until ``predicate()`` holds, re-checking at least every ``recheck``
    seconds (for state that changes without a notify); False once ``timeout`` has passed."""
    deadline = time.monotonic() + timeout
    with condition:
        while not predicate():
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                return False
            condition.wait(min(remaining, recheck))
        return True
