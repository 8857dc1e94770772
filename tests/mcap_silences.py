"""Independent check of a recording's silences with the PyPI package `mcap`: prints, as JSON, per topic, its
longest gap in log time between consecutive messages (ns) and how many gaps are at least MIN_NS long.

Usage: mcap_silences.py FILE MIN_NS"""
import json
import sys

from mcap.reader import make_reader


def main(path, min_ns):
    last, longest, long_gaps = {}, {}, {}
    with open(path, "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages(log_time_order=True):
            t = channel.topic
            if t in last:
                gap = message.log_time - last[t]
                longest[t] = max(longest.get(t, 0), gap)
                long_gaps[t] = long_gaps.get(t, 0) + (gap >= min_ns)
            last[t] = message.log_time
    print(json.dumps({t: {"longest_gap_ns": longest.get(t, 0), "long_gaps": long_gaps.get(t, 0)} for t in last}))


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]))
