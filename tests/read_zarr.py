"""Independent check of a `dexmouse export --format zarr` replay buffer, read as diffusion policy reads one: zarr 2
with numcodecs and imagecodecs' codecs registered (`imagecodecs.numcodecs.register_codecs()`), `data/<key>` arrays
whose length is `meta/episode_ends[-1]`. Then, against the dataset's own MCAP episodes (read with `mcap` and
`mcap-ros2-support`), every row: the action is the latest hand command at or before the row's time, the hand's
state the latest hand state, and every 5th row's image the latest camera frame (decoded from both sides).

Usage: read_zarr.py EXPORT DATASET     prints JSON"""
import bisect
import json
import sys

import imagecodecs
import imagecodecs.numcodecs
import numpy as np
import zarr
from mcap.reader import make_reader
from mcap_json import JsonDecoderFactory
from mcap_ros2.decoder import DecoderFactory

imagecodecs.numcodecs.register_codecs()


def latest(times, t_ns):
    """Indices of the latest sample at or before t_ns, allowing 1 us either way (float64 seconds lose ~0.2 us)."""
    return {bisect.bisect_right(times, t_ns + d) - 1 for d in (-1000, 1000)}


def main(export, dataset):
    root = zarr.open(export, mode="r")
    data, meta = root["data"], root["meta"]
    ends = meta["episode_ends"][:]
    out = {
        "zarr_version": zarr.__version__,
        "episode_ends": ends.tolist(),
        "arrays": {k: {"shape": list(data[k].shape), "dtype": str(data[k].dtype), "chunks": list(data[k].chunks),
                       "compressor": data[k].compressor.codec_id if data[k].compressor else None}
                   for k in data.array_keys()},
        "attrs": dict(root.attrs),
    }
    # What diffusion policy's ReplayBuffer asserts.
    assert ends.dtype == np.int64 and all(b > a for a, b in zip(ends, ends[1:]))
    for k in data.array_keys():
        assert data[k].shape[0] == ends[-1], (k, data[k].shape, ends[-1])
    ts = data["timestamp"][:]
    action, hand = data["action"][:], data["robot_hand_joint"][:]
    cameras = [k for k in data.array_keys() if k.startswith("camera_")]
    checked = {"rows": 0, "action_mismatches": 0, "state_mismatches": 0, "frames": 0, "frame_mismatches": 0}
    steps = []
    start = 0
    for e, end in zip(out["attrs"]["episodes"], ends):
        steps.extend(np.diff(ts[start:end]).tolist())
        streams = {}
        with open(f"{dataset}/episode-{e['episode']:06d}.mcap", "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory(), JsonDecoderFactory()])
            for _s, channel, message, msg in reader.iter_decoded_messages(log_time_order=False):
                topic = channel.topic.split("/", 3)[3]
                if topic in ("hand/command", "hand/state"):
                    streams.setdefault(topic, []).append((message.publish_time, list(msg.position)))
                elif topic.startswith("camera/") and not topic.endswith("/timing"):
                    streams.setdefault("camera_" + topic[len("camera/"):], []).append((message.publish_time, bytes(msg.data)))
        for v in streams.values():
            v.sort(key=lambda p: p[0])
        times = {k: [t for t, _ in v] for k, v in streams.items()}
        for row in range(start, end):
            t_ns = round(ts[row] * 1e9)
            for topic, arr, key in (("hand/command", action, "action_mismatches"), ("hand/state", hand, "state_mismatches")):
                width = len(streams[topic][0][1])
                ok = any(np.allclose(arr[row][:width], np.float32(streams[topic][i][1]), atol=1e-6)
                         for i in latest(times[topic], t_ns) if i >= 0)
                checked[key] += 0 if ok else 1
            if (row - start) % 5 == 0:
                for cam in cameras:
                    frame = data[cam][row]
                    ok = any(np.array_equal(frame, imagecodecs.jpeg_decode(streams[cam][i][1]))
                             for i in latest(times[cam], t_ns) if i >= 0)
                    checked["frames"] += 1
                    checked["frame_mismatches"] += 0 if ok else 1
                    out["frame_shape"] = list(frame.shape)
            checked["rows"] += 1
        start = end
    out["checked"] = checked
    out["step_s"] = {"min": min(steps), "max": max(steps)} if steps else None
    print(json.dumps(out))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
