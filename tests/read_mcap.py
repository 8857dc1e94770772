"""Independent check of a recording: read it with the `mcap` package from PyPI and print, as JSON, the
message count per topic, the channels' message encodings, and whether the file has a summary section."""
import json
import sys

from mcap.reader import make_reader


def main(path):
    counts, encodings, sequences = {}, {}, {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        for _schema, channel, message in reader.iter_messages(log_time_order=False):
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            encodings[channel.topic] = channel.message_encoding
            sequences.setdefault(channel.topic, []).append(message.sequence)
    print(json.dumps({
        "counts": counts,
        "encodings": encodings,
        "has_summary": summary is not None and summary.statistics is not None,
        "statistics_count": summary.statistics.message_count if summary and summary.statistics else None,
        "sequences_increase": {t: all(b > a for a, b in zip(s, s[1:])) for t, s in sequences.items()},
    }))


if __name__ == "__main__":
    main(sys.argv[1])
