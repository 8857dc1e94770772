"""Independent check of a recording with the PyPI packages `mcap` and `mcap-ros2-support`: prints, as JSON, the
message count per topic, the channels' message encodings, whether the file has a summary, whether sequence
numbers increase, and, with --decode, decodes EVERY message (ROS 2 CDR) and reports the values of some fields.

Usage: read_mcap.py FILE [--decode]"""
import json
import sys

from mcap.reader import make_reader
from mcap_json import JsonDecoderFactory
from mcap_ros2.decoder import DecoderFactory


def stamp_ns(header):
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def fields(topic, msg):
    if hasattr(msg, "format") and hasattr(msg, "data"):
        data = bytes(msg.data)
        return {"format": msg.format, "frame_id": msg.header.frame_id, "stamp_ns": stamp_ns(msg.header),
                "size": len(data), "jpeg_markers": data[:2] == b"\xff\xd8" and data[-2:] == b"\xff\xd9",
                "data_hex": data.hex() if topic.endswith("/camera/wrist") else None}
    if hasattr(msg, "received_ns") and hasattr(msg, "device_sequence"):
        return {"seq": msg.seq, "stamp_ns": stamp_ns(msg.header), "received_ns": msg.received_ns,
                "device_sequence": msg.device_sequence, "width": msg.width, "height": msg.height}
    if topic.endswith("/glove/state"):
        return {"seq": msg.seq, "position_ticks": list(msg.position_ticks),
                "thumb_abduction_ticks": msg.thumb_abduction_ticks}
    if hasattr(msg, "position") and hasattr(msg, "name"):
        return {"name": list(msg.name), "position": list(msg.position), "velocity": list(msg.velocity),
                "effort": list(msg.effort)}
    if hasattr(msg, "mode") and hasattr(msg, "reason"):
        return {"mode": msg.mode, "reason": msg.reason}
    if hasattr(msg, "pose"):
        p, q = msg.pose.position, msg.pose.orientation
        return {"frame_id": msg.header.frame_id, "position": [p.x, p.y, p.z], "orientation_xyzw": [q.x, q.y, q.z, q.w]}
    if hasattr(msg, "offset_ns"):
        return {"agent": msg.agent, "offset_ns": msg.offset_ns, "rtt_ns": msg.rtt_ns}
    return None


def main(path, decode):
    counts, encodings, sequences, decoded = {}, {}, {}, {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory(), JsonDecoderFactory()] if decode else [])
        summary = reader.get_summary()
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        if decode:
            messages = ((s, c, m, d) for s, c, m, d in reader.iter_decoded_messages(log_time_order=False))
        else:
            messages = ((s, c, m, None) for s, c, m in reader.iter_messages(log_time_order=False))
        for _schema, channel, message, value in messages:
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            encodings[channel.topic] = channel.message_encoding
            sequences.setdefault(channel.topic, []).append(message.sequence)
            if value is not None:
                got = fields(channel.topic, value)
                if got is not None:
                    got["publish_time"] = message.publish_time
                    got["log_time"] = message.log_time
                    decoded.setdefault(channel.topic, []).append(got)
    print(json.dumps({
        "counts": counts,
        "encodings": encodings,
        "metadata": metadata,
        "has_summary": summary is not None and summary.statistics is not None,
        "statistics_count": summary.statistics.message_count if summary and summary.statistics else None,
        "sequences_increase": {t: all(b > a for a, b in zip(s, s[1:])) for t, s in sequences.items()},
        "decoded": decoded,
    }))


if __name__ == "__main__":
    main(sys.argv[1], "--decode" in sys.argv[2:])
