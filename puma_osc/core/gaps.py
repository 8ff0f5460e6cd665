"""Where a recording has holes: gaps in the publishers' sequence numbers (no ROS here).

A DDS writer numbers its samples 1, 2, 3, ...; rmw gives the number of each received sample
(``publication_sequence_number`` of the message info). A reliable reader gets them in order, so
a jump forward means samples it never got: a KEEP_LAST writer dropped them from its history
before it could repair them (e.g. while the link to the reader was cut). ``GapTracker`` keeps,
per topic, the last number and receive time, and records each jump as a ``Gap``.

The numbers are per writer and the message info does not say which writer sent a sample, so a
topic is checked only while it has one publisher (its matched count): with two the numbers
interleave. A number that does not go forward (a new writer, a restart) starts the count anew.
"""

from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class Gap:
    """Samples of one publisher that a reader never got.

    Attributes:
        topic: the topic.
        first_missing, last_missing: the sequence numbers of the first and last missing sample.
        missing: how many are missing (last - first + 1) [-].
        after_log_time_ns: receive (log) time of the last sample before the gap [ns].
        before_log_time_ns: receive (log) time of the first sample after it [ns].
    """

    topic: str
    first_missing: int
    last_missing: int
    missing: int
    after_log_time_ns: int
    before_log_time_ns: int

    def as_dict(self) -> dict:
        return asdict(self)


class GapTracker:
    """Gaps per topic from the sequence numbers of the received samples (module docstring)."""

    def __init__(self):
        self._last = {}  # topic -> (sequence number, log time [ns]) of the last sample
        self.gaps = []
        self.unchecked = {}  # topic -> samples received while it had several publishers

    def note(self, topic: str, sequence: int, log_time_ns: int, publishers: int = 1):
        """One received sample; returns the Gap it reveals, or None. ``publishers``: the
        topic's matched publishers when it came (not checked unless 1)."""
        if publishers != 1:
            self._last.pop(topic, None)
            self.unchecked[topic] = self.unchecked.get(topic, 0) + 1
            return None
        last = self._last.get(topic)
        self._last[topic] = (int(sequence), int(log_time_ns))
        if last is None or sequence <= last[0]:
            return None
        if sequence == last[0] + 1:
            return None
        gap = Gap(topic, last[0] + 1, int(sequence) - 1, int(sequence) - last[0] - 1, last[1],
                  int(log_time_ns))
        self.gaps.append(gap)
        return gap

    def missing(self) -> dict:
        """``{topic: samples missing}`` over every gap."""
        out = {}
        for g in self.gaps:
            out[g.topic] = out.get(g.topic, 0) + g.missing
        return out


def missing_by_topic(gaps) -> dict:
    """``{topic: samples missing}`` of gap dicts as the bag stores them (``Gap.as_dict``)."""
    out = {}
    for g in gaps:
        out[g['topic']] = out.get(g['topic'], 0) + int(g['missing'])
    return out


def explained_by_gaps(published: dict, recorded: dict, gaps) -> tuple:
    """Whether every shortfall (published - recorded, per topic) is exactly the samples the
    recorder's gaps say it missed. Returns ``(True, [])`` or ``(False, [why per topic])``."""
    missing = missing_by_topic(gaps)
    why = []
    for topic in sorted(set(published) | set(missing)):
        p = published.get(topic)
        if p is None:
            continue
        short = int(p) - int(recorded.get(topic, 0))
        if short != missing.get(topic, 0):
            why.append(f'{topic}: published {p}, recorded {recorded.get(topic, 0)}, the '
                       f"recorder's gaps say {missing.get(topic, 0)} missing")
    return not why, why
