"""Writes the given messages (per topic: count and payload size) with the Python mcap writer (chunked, lz4, as
the recorder writes) and prints the CPU time it took as JSON. Used by benches/recorder_feed.rs."""
import json
import os
import sys
import time

from mcap.writer import CompressionType, Writer


def main(spec_json, path):
    spec = json.loads(spec_json)
    payloads = {s["topic"]: os.urandom(s["size"]) for s in spec}
    start = time.process_time()
    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.LZ4)
        w.start(profile="ros2", library="bench")
        channels = {}
        for s in spec:
            schema = w.register_schema(name=s["topic"], encoding="ros2msg", data=b"")
            channels[s["topic"]] = w.register_channel(topic=s["topic"], message_encoding="cdr", schema_id=schema)
        total = max(s["count"] for s in spec)
        # Interleave the streams as they arrive in time.
        for i in range(total):
            for s in spec:
                if i * s["count"] // total != (i + 1) * s["count"] // total:
                    t = time.time_ns()
                    w.add_message(channel_id=channels[s["topic"]], log_time=t, data=payloads[s["topic"]],
                                  publish_time=t, sequence=i)
        w.finish()
    print(json.dumps({"cpu_s": time.process_time() - start, "bytes": os.path.getsize(path)}))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
