"""Writer CPU per frame: the `mcap` library vs `foxglove-sdk`, same frames, same process.

A 640x480 JPEG (encoded once, outside the timing: both libraries get the same bytes) as a
CompressedImage plus one JSON tick message per frame, zstd chunks, into a file on /tmp.
Run: python tools/mcap_vs_foxglove.py [--frames N]  (foxglove-sdk need not be installed in the
venv: put it on PYTHONPATH, e.g. `pip install --target DIR foxglove-sdk`).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

import cv2
import numpy as np


def frame_image(seed: int) -> np.ndarray:
    img = cv2.GaussianBlur(np.random.default_rng(seed).integers(0, 255, (480, 640, 3), dtype=np.uint8), (7, 7), 3)
    cv2.circle(img, (320, 240), 60, (0, 0, 255), -1)
    return img


def jpeg(img: np.ndarray, quality: int = 75) -> bytes:
    return cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])[1].tobytes()


TICK = {"t": 0.0, "frame_seq": 0, "detections": [{"detector": "color", "label": "red", "center": [320, 240]}],
        "decision": {"source": "track", "motors": [100, 100], "stop": False}, "stages_ms": {"total": 3.1}}


def run_mcap(path: str, jpegs: list[bytes], n: int, compression: str = "zstd") -> float:
    from rovi.record import channels as c
    from mcap.writer import CompressionType, Writer

    t0 = time.process_time()
    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType[compression.upper()])
        w.start("rovi", "bench")
        ids = {}
        for topic in (c.IMAGE, c.TICK):
            sid = w.register_schema(c.TOPICS[topic], c.SCHEMA_ENCODING, c.schema_bytes(c.TOPICS[topic]))
            ids[topic] = w.register_channel(topic, c.MESSAGE_ENCODING, sid)
        for i in range(n):
            ns = time.time_ns()
            w.add_message(ids[c.IMAGE], ns, c.image_json(jpegs[i % len(jpegs)], ns), ns, i)  # as the recorder does
            w.add_message(ids[c.TICK], ns, c.encode({**TICK, "t": i / 30, "frame_seq": i}), ns, i)
        w.finish()
    return time.process_time() - t0


def run_foxglove(path: str, jpegs: list[bytes], n: int) -> float:
    import foxglove
    from foxglove.channels import CompressedImageChannel
    from foxglove.messages import CompressedImage, Timestamp

    t0 = time.process_time()
    with foxglove.open_mcap(path, allow_overwrite=True):
        image = CompressedImageChannel("/camera/image")
        tick = foxglove.Channel("/rovi/tick", schema={"type": "object"})
        for i in range(n):
            ns = time.time_ns()
            image.log(CompressedImage(timestamp=Timestamp(ns // 10**9, ns % 10**9), frame_id="camera", data=jpegs[i % len(jpegs)],
                                      format="jpeg"), log_time=ns)
            tick.log({**TICK, "t": i / 30, "frame_seq": i}, log_time=ns)
    return time.process_time() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=300)
    args = ap.parse_args()
    images = [frame_image(seed) for seed in range(args.frames)]  # distinct frames: zstd must not dedupe them
    t0 = time.process_time()
    jpegs = [jpeg(img) for img in images]
    out = {"jpeg_bytes_mean": sum(map(len, jpegs)) // len(jpegs),
           "jpeg_encode_us": round((time.process_time() - t0) / len(images) * 1e6, 1)}
    runs = [("mcap zstd", lambda p: run_mcap(p, jpegs, args.frames, "zstd")),
            ("mcap lz4", lambda p: run_mcap(p, jpegs, args.frames, "lz4")),
            ("mcap none", lambda p: run_mcap(p, jpegs, args.frames, "none")),
            ("foxglove-sdk zstd", lambda p: run_foxglove(p, jpegs, args.frames))]
    with tempfile.TemporaryDirectory() as tmp:
        for name, fn in runs:
            path = os.path.join(tmp, name.replace(" ", "_") + ".mcap")
            try:
                best = min(fn(path) for _ in range(3))
            except ImportError as exc:
                out[name] = f"not installed ({exc})"
                continue
            out[name] = {"cpu_us_per_frame": round(best / args.frames * 1e6, 1), "file_bytes": os.path.getsize(path)}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
