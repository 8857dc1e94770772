"""Independent check of a `dexmouse export --format lerobot` dataset, re-implementing what LeRobot (v3.0) loads and
checks, with pyarrow, pandas and PyAV (LeRobot itself needs torch, a 4 GB install):

- meta/info.json: codebase version 3.x, an integer fps, the five default features, video features with
  names (height, width, channels); total_frames and total_episodes equal to the tables';
- the data files: every column's arrow type from its feature (vectors as fixed_size_list<float32>[D]), `index`
  equal to the row position, each episode's `frame_index` 0..len-1 and `timestamp` = frame_index / fps;
- meta/tasks.parquet read by pandas with `task` as its index, so `tasks.iloc[task_index].name` is the text;
- meta/episodes: episode_index 0..E-1, rows and data files that match the data, video spans of length / fps;
- every video: H.264, yuv420p, the feature's size, average rate = fps, frame i presented at i / fps, and every
  episode's frame k found at from_timestamp + k / fps within LeRobot's 1e-4 s tolerance;
- meta/stats.json: every non-string feature with min, max, mean, std, count, q01..q99 in the right shapes, the
  vectors' equal to numpy's on the data, the images' within 0.02 of the decoded frames';
- with a zarr export of the same dataset at the same rate (JPEG frames as recorded), each video frame's PSNR
  against the recorded frame it encodes.

Usage: read_lerobot.py EXPORT [ZARR_EXPORT]     prints JSON"""
import glob
import json
import math
import os
import sys

import av
import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

TOLERANCE_S = 1e-4
STATS = ("min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99")


def main(root, zarr_export=None):
    info = json.load(open(f"{root}/meta/info.json"))
    out = {"info": info}
    assert int(info["codebase_version"].lstrip("v").split(".")[0]) >= 3, info["codebase_version"]
    fps = info["fps"]
    assert isinstance(fps, int) and fps > 0
    features = info["features"]
    for name, dtype in (("timestamp", "float32"), ("frame_index", "int64"), ("episode_index", "int64"),
                        ("index", "int64"), ("task_index", "int64")):
        assert features[name]["dtype"] == dtype and features[name]["shape"] == [1], (name, features[name])
    videos = {k: f for k, f in features.items() if f["dtype"] == "video"}
    for k, f in videos.items():
        assert k.startswith("observation.images.") and f["names"][2] in ("channel", "channels"), (k, f)
        assert f["info"]["video.codec"] == "h264" and f["info"]["video.pix_fmt"] == "yuv420p", f

    # The frame table, as LeRobot's `load_nested_dataset` concatenates it.
    files = sorted(glob.glob(f"{root}/data/chunk-*/file-*.parquet"))
    tables = [pq.read_table(p) for p in files]
    data = pa.concat_tables(tables)
    for name, f in features.items():
        if f["dtype"] == "video":
            assert name not in data.column_names
            continue
        t = data.schema.field(name).type
        if f["shape"] == [1]:
            assert str(t) == f["dtype"].replace("float32", "float"), (name, t)
        else:
            assert pa.types.is_fixed_size_list(t) and t.list_size == f["shape"][0], (name, t)
            assert t.value_type == pa.float32(), (name, t)
            assert len(f["names"]) == f["shape"][0], name
    n = data.num_rows
    assert n == info["total_frames"], (n, info["total_frames"])
    index = data["index"].to_numpy()
    assert (index == np.arange(n)).all(), "index is not the row position"
    ep_col, frame_col = data["episode_index"].to_numpy(), data["frame_index"].to_numpy()
    ts_col = data["timestamp"].to_numpy()

    tasks = pd.read_parquet(f"{root}/meta/tasks.parquet")
    assert tasks.index.name == "task", tasks
    assert len(tasks) == info["total_tasks"]
    task_text = [tasks.iloc[int(k)].name for k in tasks["task_index"]]
    assert all(isinstance(t, str) for t in task_text), task_text
    out["tasks"] = task_text

    episodes = pq.read_table(f"{root}/meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert [e["episode_index"] for e in episodes] == list(range(info["total_episodes"]))
    assert info["splits"]["train"] == f"0:{len(episodes)}"
    out["episodes"] = []
    for e in episodes:
        a, b = e["dataset_from_index"], e["dataset_to_index"]
        assert b - a == e["length"] > 0, e
        rows = np.nonzero(ep_col == e["episode_index"])[0]
        assert rows.tolist() == list(range(a, b)), "an episode's rows are not contiguous"
        assert (frame_col[a:b] == np.arange(b - a)).all()
        assert np.array_equal(ts_col[a:b], (np.arange(b - a) / fps).astype(np.float32)), "timestamp != frame/fps"
        path = info["data_path"].format(chunk_index=e["data/chunk_index"], file_index=e["data/file_index"])
        in_file = pq.read_table(f"{root}/{path}", columns=["episode_index"])["episode_index"].to_numpy()
        assert (in_file == e["episode_index"]).sum() == e["length"], "the episode is not in its data file"
        assert task_text[int(data["task_index"][a].as_py())] == e["tasks"][0]
        for k in videos:
            span = e[f"videos/{k}/to_timestamp"] - e[f"videos/{k}/from_timestamp"]
            assert abs(span - e["length"] / fps) < 1e-9, (k, e)
        out["episodes"].append({"episode_index": e["episode_index"], "length": e["length"], "task": e["tasks"][0],
                                "source_episode": e["dexmouse/source_episode"], "outcome": e["dexmouse/outcome"]})

    # The videos: their frames' times, and LeRobot's lookup of each episode's frames by timestamp.
    decoded = {}
    out["videos"] = {}
    for k, f in videos.items():
        by_file = {}
        for e in episodes:
            by_file.setdefault((e[f"videos/{k}/chunk_index"], e[f"videos/{k}/file_index"]), []).append(e)
        frames, checked, worst = [], 0, 0.0
        for (chunk, file), eps in sorted(by_file.items()):
            path = f"{root}/" + info["video_path"].format(video_key=k, chunk_index=chunk, file_index=file)
            with av.open(path) as container:
                stream = container.streams.video[0]
                assert stream.codec_context.name == "h264", stream.codec_context.name
                assert stream.codec_context.pix_fmt == "yuv420p", stream.codec_context.pix_fmt
                assert (stream.codec_context.height, stream.codec_context.width) == tuple(f["shape"][:2])
                assert stream.average_rate == fps, (stream.average_rate, fps)
                times, pictures = [], []
                for frame in container.decode(stream):
                    times.append(float(frame.pts * stream.time_base))
                    pictures.append(frame.to_ndarray(format="rgb24"))
            assert len(times) == sum(e["length"] for e in eps), (path, len(times))
            for i, t in enumerate(times):
                assert abs(t - i / fps) < 1e-9, f"{path}: frame {i} at {t} s, not {i / fps}"
            for e in eps:
                start = e[f"videos/{k}/from_timestamp"]
                for j in range(e["length"]):
                    query = start + float(np.float32(j / fps))
                    nearest = min(range(len(times)), key=lambda i: abs(times[i] - query)) if j == 0 else nearest + 1
                    err = abs(times[nearest] - query)
                    worst = max(worst, err)
                    assert err < TOLERANCE_S, f"{k} episode {e['episode_index']} frame {j}: {err} s off"
                    checked += 1
                frames.extend(pictures[round(start * fps):round(start * fps) + e["length"]])
        decoded[k] = frames
        out["videos"][k] = {"frames": len(frames), "checked": checked, "worst_time_error_s": worst}

    # The statistics.
    stats = json.load(open(f"{root}/meta/stats.json"))
    for name, f in features.items():
        if f["dtype"] == "string":
            continue
        assert set(STATS) <= set(stats[name]), (name, stats[name].keys())
        shape = [3, 1, 1] if f["dtype"] == "video" else [f["shape"][0]]
        for s in STATS:
            want = [1] if s == "count" else shape
            assert list(np.shape(stats[name][s])) == want, (name, s, np.shape(stats[name][s]))
    for name in ("observation.state", "action"):
        values = np.stack(data[name].to_numpy(zero_copy_only=False)).astype(np.float64)
        for s, got in (("min", values.min(0)), ("max", values.max(0)), ("mean", values.mean(0))):
            assert np.allclose(stats[name][s], got, rtol=1e-5, atol=1e-5), (name, s)
        assert stats[name]["count"] == [n]
    for k, frames in decoded.items():
        mean = np.stack(frames).reshape(-1, 3).mean(0) / 255
        got = np.array(stats[k]["mean"]).reshape(3)
        assert np.abs(mean - got).max() < 0.02, (k, mean, got)
        out["videos"][k]["mean_rgb"] = mean.tolist()

    # Against the recorded frames, through the zarr export (which holds them as recorded).
    if zarr_export:
        import imagecodecs.numcodecs
        import zarr
        imagecodecs.numcodecs.register_codecs()
        z = zarr.open(zarr_export, mode="r")
        for k, frames in decoded.items():
            recorded = z["data"]["camera_" + k.split(".")[-1]]
            assert recorded.shape[0] == len(frames), (recorded.shape, len(frames))
            psnr = []
            for i in range(0, len(frames), 7):
                mse = np.mean((frames[i].astype(np.float64) - recorded[i].astype(np.float64)) ** 2)
                psnr.append(99.0 if mse == 0 else 10 * math.log10(255 ** 2 / mse))
            out["videos"][k]["psnr_db"] = {"min": min(psnr), "mean": sum(psnr) / len(psnr)}
    out["files"] = {"data": len(files), "video": len(glob.glob(f"{root}/videos/*/chunk-*/file-*.mp4"))}
    out["bytes"] = sum(os.path.getsize(p) for p in glob.glob(f"{root}/**/*", recursive=True) if os.path.isfile(p))
    print(json.dumps(out))


if __name__ == "__main__":
    main(*sys.argv[1:])
