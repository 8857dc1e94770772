"""The channels of a recording and the fingerprints of their messages, read with the PyPI `mcap` reader (for
tests/foxglove.rs, which compares them with what a Foxglove client got live). Prints JSON:
{"channels": [{"topic", "encoding", "schemaName", "schemaEncoding", "schema"}], "payloads": {topic: [sha256[:16]]}}

Usage: mcap_channels.py FILE"""
import hashlib
import json
import sys

from mcap.reader import make_reader

channels, payloads = {}, {}
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f)
    for schema, channel, message in reader.iter_messages():
        channels[channel.topic] = {
            "topic": channel.topic,
            "encoding": channel.message_encoding,
            "schemaName": schema.name if schema else "",
            "schemaEncoding": schema.encoding if schema else "",
            "schema": schema.data.decode() if schema else "",
        }
        payloads.setdefault(channel.topic, []).append(hashlib.sha256(message.data).hexdigest()[:16])
print(json.dumps({"channels": sorted(channels.values(), key=lambda c: c["topic"]), "payloads": payloads}))
