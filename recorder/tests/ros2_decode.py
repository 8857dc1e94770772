#!/usr/bin/env python3
"""Decode every message of an MCAP file as ROS 2 and print the decoded values as JSON.

Usage: ros2_decode.py FILE.mcap

Needs the PyPI packages `mcap` and `mcap-ros2-support` (the versions pinned in scripts/requirements-test.txt).
Every message must have message encoding "cdr" and a schema of encoding "ros2msg"; it is decoded with
mcap_ros2's DecoderFactory, then encoded again from the decoded values with mcap_ros2's own CDR writer, and the
bytes compared with the original (`reencoded_equal`), which catches padding or trailing bytes that decoding alone
would skip over.

Prints one JSON object on stdout:
    {"messages": [{"topic", "schema", "sequence", "log_time", "publish_time", "data_len", "reencoded_equal",
                   "message": {field: value, ...}}, ...]}
with nested messages as objects, arrays as lists and uint8[] as lists of ints. Exits non-zero, with the reason on
stderr, if any message cannot be decoded.
"""

import json
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

try:
    from mcap_ros2._dynamic import serialize_dynamic
except ImportError as e:  # A private module: pinned by version, but fail with a clear reason if it moves.
    sys.exit(f"mcap_ros2._dynamic.serialize_dynamic is not available in this mcap-ros2-support: {e}")


def to_plain(value):
    """A decoded ROS 2 value as JSON-ready Python values."""
    if isinstance(value, (bytes, bytearray, memoryview)):
        return list(bytes(value))
    if isinstance(value, (list, tuple)):
        return [to_plain(v) for v in value]
    if hasattr(type(value), "_type") and hasattr(type(value), "__slots__"):
        return {name: to_plain(getattr(value, name)) for name in type(value).__slots__}
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise TypeError(f"cannot express a {type(value).__name__} as JSON")


def main(argv):
    if len(argv) != 2:
        sys.exit(f"usage: {argv[0]} FILE.mcap")
    encoders = {}
    out = []
    with open(argv[1], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            if channel.message_encoding != "cdr" or schema is None or schema.encoding != "ros2msg":
                sys.exit(f"{channel.topic}: not a cdr message with a ros2msg schema")
            if schema.id not in encoders:
                encoders[schema.id] = serialize_dynamic(schema.name, schema.data.decode())[schema.name]
            reencoded = encoders[schema.id](decoded)
            out.append(
                {
                    "topic": channel.topic,
                    "schema": schema.name,
                    "sequence": message.sequence,
                    "log_time": message.log_time,
                    "publish_time": message.publish_time,
                    "data_len": len(message.data),
                    "reencoded_equal": bytes(reencoded) == bytes(message.data),
                    "message": to_plain(decoded),
                }
            )
    json.dump({"messages": out}, sys.stdout, allow_nan=False)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main(sys.argv)
