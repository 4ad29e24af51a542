"""Time sanity for a stream of stamped samples, judged on the receiver's own monotonic clock.

Plain Python (no rclpy): the controller, simulator, bridge and recorder nodes share it.

A sample's stamp is trusted only if it is consistent with the stream it belongs to: it must be
newer than the last accepted stamp, and not further ahead of it than the receiver's own clock has
advanced since then plus ``max_jump_ns`` (a few hundred periods). One far-future stamp is thus a
rejected sample, not the new reference: the samples after it are judged against the last good
stamp and go on being accepted. A stream that really restarts (a new run, a plant restarted with
a new time base) is adopted once nothing has been accepted for ``resync_after_ns`` of the
receiver's clock: the next sample starts a new stream (counted as a resync).
"""
from __future__ import annotations

#: Verdicts of :meth:`StampGuard.check`.
ACCEPT = 'accept'          # in sequence: use it
RESYNC = 'resync'          # first sample of a new stream (after silence): use it, restart the history
DUPLICATE = 'duplicate'    # the same stamp again (a retry)
REORDERED = 'reordered'    # slightly older than the last accepted one (best-effort reordering)
JUMP = 'jump'              # implausibly far ahead of or behind the stream: reject


class StampGuard:
    """Judge each stamp against the stream so far and the receiver's monotonic clock.

    A stamp :math:`s` arriving at receiver time :math:`m`, with :math:`(s_0, m_0)` the last
    accepted pair, is in sequence when

    .. math:: 0 < s - s_0 \\le (m - m_0) + J

    with :math:`J` = ``max_jump_ns``; :math:`-J \\le s - s_0 < 0` is a reordered sample, anything
    outside both a jump. Neither a reordered nor a jumped sample moves :math:`(s_0, m_0)`.

    Parameters
    ----------
    max_jump_ns : int
        Largest plausible lead of a stamp over the own-clock extrapolation of the stream, and the
        largest backwards step still counted as reordering rather than a jump [ns].
    resync_after_ns : int
        With nothing accepted for this long (own clock), the next stamp starts a new stream [ns].
    """

    def __init__(self, max_jump_ns: int, resync_after_ns: int):
        if not (max_jump_ns > 0 and resync_after_ns > 0):
            raise ValueError(f'max_jump_ns and resync_after_ns must be > 0, got {max_jump_ns}, {resync_after_ns}')
        self.max_jump_ns = int(max_jump_ns)
        self.resync_after_ns = int(resync_after_ns)
        self.counts = {'stamp_jumps': 0, 'reordered': 0, 'duplicates': 0, 'resyncs': 0}
        self.reset()

    def reset(self) -> None:
        """Forget the stream (the next stamp starts a new one); counters are kept."""
        self.last_stamp_ns: int | None = None
        self.last_mono_ns = 0
        self.last_jump_ns = 0   # signed lead of the last rejected jump over the stream (for messages)

    def check(self, stamp_ns: int, mono_ns: int) -> str:
        """Classify ``stamp_ns`` received at own monotonic time ``mono_ns``; accept moves the stream.

        Returns
        -------
        str
            :data:`ACCEPT`, :data:`RESYNC`, :data:`DUPLICATE`, :data:`REORDERED` or :data:`JUMP`.
        """
        last = self.last_stamp_ns
        if last is None:
            self.last_stamp_ns, self.last_mono_ns = stamp_ns, mono_ns
            return ACCEPT
        d = stamp_ns - last
        if d == 0:
            self.counts['duplicates'] += 1
            return DUPLICATE
        elapsed = mono_ns - self.last_mono_ns
        if 0 < d <= elapsed + self.max_jump_ns:
            self.last_stamp_ns, self.last_mono_ns = stamp_ns, mono_ns
            return ACCEPT
        if elapsed > self.resync_after_ns:
            # nothing accepted for a while: this is a new stream (a restarted plant, a new run)
            self.counts['resyncs'] += 1
            self.last_stamp_ns, self.last_mono_ns = stamp_ns, mono_ns
            return RESYNC
        if -self.max_jump_ns <= d < 0:
            self.counts['reordered'] += 1
            return REORDERED
        self.counts['stamp_jumps'] += 1
        self.last_jump_ns = d
        return JUMP
