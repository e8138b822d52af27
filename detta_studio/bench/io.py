"""Reading and decoding camera frames from an MCAP, against bare ``cv2.imdecode`` of the same JPEG bytes.

All run in the same process, alternating, on the same bytes; the figure that matters is the ratio
(recording frames/s ÷ bare-decode frames/s; target >= 0.9). ``Recording.frames()`` decodes in two worker
threads ahead of the consumer (its default), so on an idle 2-core machine it can beat the single-threaded bare
loop; ``prefetch=0`` decodes in the calling thread, like the bare loop, and is the like-for-like figure. Opening the
recording is included in its time. Depth is not read.
"""

from __future__ import annotations

import argparse
import platform
import time

import cv2
import numpy as np


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recording", nargs="?", help="MCAP with JPEG frames (default: the synthetic sample, generated if missing)")
    parser.add_argument("--repeats", type=int, default=5, help="alternating rounds of each; the best round counts (default 5)")


def _bare_decode(jpegs: list[bytes]) -> float:
    start = time.perf_counter()
    for data in jpegs:
        cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    return time.perf_counter() - start


def _recording_decode(path: str, prefetch: int) -> float:
    """Seconds to open the recording and decode all its colour frames."""
    from detta_studio.recording.reader import Recording

    start = time.perf_counter()
    with Recording(path) as recording:
        for _ in recording.frames(depth=False, prefetch=prefetch):
            pass
    return time.perf_counter() - start


def run(args: argparse.Namespace) -> dict:
    from detta_studio.errors import DettaError
    from detta_studio.recording.reader import Recording
    from detta_studio.synthetic.sample import sample_recording

    path = args.recording or str(sample_recording())
    with Recording(path) as recording:
        encoded = [recording.encoded_image(m, s, c) for _, s, c, m in recording.raw_images()]
        info = recording.info
    if not encoded or any(e is None or e[1].lower() not in ("jpeg", "jpg") for e in encoded):
        raise DettaError(f"{path}: the camera topic does not hold JPEG frames only")
    jpegs = [data for data, _ in encoded]
    bare, ours, serial = [], [], []
    for _ in range(max(1, args.repeats)):
        bare.append(_bare_decode(jpegs))
        ours.append(_recording_decode(path, prefetch=4))
        serial.append(_recording_decode(path, prefetch=0))
    frames = len(jpegs)
    result = {
        "recording": path,
        "frames": frames,
        "width": info.width,
        "height": info.height,
        "frames_per_s": frames / min(ours),
        "bare_decode_frames_per_s": frames / min(bare),
        "serial_frames_per_s": frames / min(serial),
        "machine": f"{platform.machine()}, {cv2.getNumThreads()} OpenCV threads, Python {platform.python_version()}",
    }
    result["ratio"] = result["frames_per_s"] / result["bare_decode_frames_per_s"]
    result["serial_ratio"] = result["serial_frames_per_s"] / result["bare_decode_frames_per_s"]
    return result


def format_table(result: dict) -> str:
    return "\n".join([
        f"{result['frames']} frames {result['width']}x{result['height']} from {result['recording']}",
        f"{'reader':<28} {'frames/s':>10}",
        f"{'Recording.frames()':<34} {result['frames_per_s']:>10.1f}",
        f"{'Recording.frames(prefetch=0)':<34} {result['serial_frames_per_s']:>10.1f}",
        f"{'bare cv2.imdecode':<34} {result['bare_decode_frames_per_s']:>10.1f}",
        f"ratio {result['ratio']:.3f} (target >= 0.9); decoding in the calling thread: {result['serial_ratio']:.3f}",
    ])
