"""Realtime helpers for the 1 kHz threads (Linux; harmless no-ops elsewhere)."""
from __future__ import annotations

PR_SET_TIMERSLACK = 29


def reduce_timer_slack(slack_ns: int = 1000) -> None:
    """Ask Linux for ``slack_ns`` timer slack on the calling thread (default 50 µs) so sleeps end on time."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_TIMERSLACK, int(slack_ns), 0, 0, 0)
    except (OSError, AttributeError):
        pass
