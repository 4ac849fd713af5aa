"""Lists of ids as ``taskset -c`` writes CPUs: '3', '0,2-3' (a CPU list, a camera's robots)."""

from viscover_ros.util.errors import ConfigError


def parse_ids(text, malformed, bad_range, hi=None):
    """Return the ids of ``text`` ('3', '0,2-3'), a sorted tuple of ints; () for an empty text.

    malformed: the ConfigError message of a text that is not such a list, with ``{text}``;
    bad_range: that of a part below 0, reversed or above ``hi`` (None: no bound), with
    ``{text}`` and ``{part}``.
    """
    text = str(text).strip()
    if not text:
        return ()
    ids = set()
    for part in text.split(','):
        part = part.strip()
        lo, sep, top = part.partition('-')
        try:
            first, last = int(lo), int(top if sep else lo)
        except ValueError:
            raise ConfigError(malformed.format(text=text)) from None
        if first < 0 or last < first or (hi is not None and last > hi):
            raise ConfigError(bad_range.format(text=text, part=part))
        ids.update(range(first, last + 1))
    return tuple(sorted(ids))
