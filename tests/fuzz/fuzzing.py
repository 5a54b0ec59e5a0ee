"""The fuzz suite's settings: a few examples in the test suite, the full procedure on demand.

    python -m pytest tests/fuzz                           # the suite's share: seconds, fixed examples
    HYPOTHESIS_PROFILE=long python -m pytest tests/fuzz   # the full procedure: ~50x the examples, random

Every example must end in a clean error (``UserError``, or the command line's one ``error:``
line) or a valid result, within ``TIME_BOUND_S``: a hang becomes a failure (SIGALRM), not a
stuck suite; hypothesis's own deadline catches the slow ones.
"""

import contextlib
import os
import signal
import sys
from datetime import timedelta
from pathlib import Path

from hypothesis import HealthCheck, settings

sys.path.insert(0, str(Path(__file__).parents[1] / "runs"))  # simrun, the run-file helpers

LONG = os.environ.get("HYPOTHESIS_PROFILE") == "long"
SCALE = 50 if LONG else 1
TIME_BOUND_S = 60.0

settings.register_profile("default", derandomize=True, deadline=timedelta(seconds=20), print_blob=True,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
settings.register_profile("long", deadline=timedelta(seconds=20), print_blob=True,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
settings.load_profile("long" if LONG else "default")


def examples(n: int) -> settings:
    """``n`` examples in the suite, ``SCALE * n`` in the long profile."""
    return settings(max_examples=n * SCALE)


class Hang(Exception):
    """An example that did not end within the time bound."""


@contextlib.contextmanager
def time_bound(seconds: float = TIME_BOUND_S):
    def expired(signum, frame):
        raise Hang(f"no result after {seconds} s")

    previous = signal.signal(signal.SIGALRM, expired)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def one_line_error(message: str, source: str) -> None:
    """A clean error: one line, naming its file, short enough to read."""
    assert "\n" not in message and message.startswith(source), message
    assert len(message) < 1000, message
