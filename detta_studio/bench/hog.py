"""HOG with and without the ground-plane scan, side by side: frames/s, recall and precision per recording.

``full`` is the detector as it was before the ground-plane scan: OpenCV's multi-scale scan over the whole image
(gated by the ground plane only where the frames carry their own geometry, as the synthetic scene's do).
``ground`` is today's ``hog`` as ``make_detector("hog", recording)`` builds it: with the frame's geometry, else the
recording's Tsai calibration (PETS09-S2L1), only the rows where a 1.4–2.1 m person can stand are scanned, on
every other level of the full scan's pyramid (``HogConfig.ground_scale_step``). Both run on the same frames, alternating frame by frame; recall and precision count one-to-one matches
(IoU ≥ 0.5) against the ground-truth people (not ignored, at least half visible).

Default recordings: the synthetic sample (seed 0) and PETS09-S2L1, imported into a temporary folder from
``../shared/data`` with the video ``get_pets_video.sh`` fetches (about a minute; pass an imported ``.mcap`` to skip).
"""

from __future__ import annotations

import argparse
import platform
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from detta_studio.detect.hog import HogConfig

DETECTORS = ("full", "ground")
MIN_IOU = 0.5


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recordings", nargs="*", help="MCAP recordings with gt tracks (default: synthetic seed 0 and PETS09-S2L1)")
    parser.add_argument("--frames", type=int, default=20, help="frames per recording, spread over it (default 20)")
    parser.add_argument("--upscale", type=float, default=1.0,
                        help="both detectors enlarge the image by this factor first (HogConfig.upscale; default 1)")
    parser.add_argument("--height-tolerance", type=float, default=HogConfig.height_tolerance,
                        help="the ground-plane gate's factor on 1.4-2.1 m (HogConfig.height_tolerance; default 1.2, "
                             "1 = the strict range)")
    parser.add_argument("--ground-step", type=float, default=HogConfig.ground_scale_step,
                        help="the ground scan's pyramid step (HogConfig.ground_scale_step; default 1.05², "
                             "1.05 = every level, as the full scan)")


def _matches(truth: np.ndarray, boxes: np.ndarray) -> int:
    """One-to-one matches of IoU at least MIN_IOU between (G, 4) and (D, 4) boxes."""
    from scipy.optimize import linear_sum_assignment

    from detta_studio.geometry import iou_matrix

    if len(truth) == 0 or len(boxes) == 0:
        return 0
    iou = iou_matrix(truth, boxes)
    rows, cols = linear_sum_assignment(-iou)
    return int((iou[rows, cols] >= MIN_IOU).sum())


def level_costs(detector, frame) -> list[dict]:
    """Where the ground scan's time goes on one frame: per planned level (run one after another, best of 3), its
    scale, window rows scanned, rows HOG features are computed on, level size and ms."""
    from detta_studio.detect.hog import strip_rows

    gray = detector.grey_input(frame)
    detector.detect(frame)
    costs = []
    for level in detector.last_plan or []:
        level_hw = (round(gray.shape[0] / level.scale), round(gray.shape[1] / level.scale))
        times = []
        for _ in range(3):
            start = time.perf_counter()
            detector.scan_level(gray, level)
            times.append(time.perf_counter() - start)
        costs.append({"scale": level.scale, "window_rows": (level.last_row - level.first_row) // detector.config.win_stride_px + 1,
                      "feature_rows": strip_rows(level, level_hw[0]), "level_hw": list(level_hw),
                      "ms": 1000 * min(times)})
    return costs


def pixel_share(costs: list[dict], image_hw: tuple[int, int], scale_step: float) -> float:
    """The ground scan's level pixels (feature rows × level width) over the full scan's (every level, whole)."""
    from detta_studio.detect.hog import pyramid_scales

    full = sum(round(image_hw[0] / s) * round(image_hw[1] / s) for s in pyramid_scales(image_hw, scale_step))
    return sum(level["feature_rows"] * level["level_hw"][1] for level in costs) / full


def bench_recording(path: str, frames: int, upscale: float = 1.0, height_tolerance: float = HogConfig.height_tolerance,
                    ground_step: float = HogConfig.ground_scale_step) -> dict:
    """Frames/s (wall clock), CPU ms per frame (this process's, all its threads: on a shared machine the steadier
    measure of work), recall and precision of both detectors on ``frames`` frames of one recording, and the ground
    scan's per-level cost on the first of them."""
    from detta_studio.detect import DetectionConfig, make_detector
    from detta_studio.detect.hog import HogDetector
    from detta_studio.errors import DettaError
    from detta_studio.recording.reader import Recording

    with Recording(path) as recording:
        truth = recording.ground_truth()
        if not truth:
            raise DettaError(f"{path}: no ground-truth tracks to score detections against")
        indices = sorted(truth)
        picks = [indices[k] for k in np.unique(np.linspace(0, len(indices) - 1, frames).astype(int))]
        detectors = {"full": HogDetector(HogConfig(ground_scan=False, upscale=upscale, height_tolerance=height_tolerance)),
                     "ground": make_detector("hog", recording, DetectionConfig(
                         hog=HogConfig(upscale=upscale, height_tolerance=height_tolerance, ground_scale_step=ground_step)))}
        seconds, cpu_seconds = dict.fromkeys(DETECTORS, 0.0), dict.fromkeys(DETECTORS, 0.0)
        found, detected = dict.fromkeys(DETECTORS, 0), dict.fromkeys(DETECTORS, 0)
        people = 0
        levels = []
        for index in picks:
            frame = recording.frame(index)
            gt = truth[index]
            wanted = gt.tracks.boxes[(gt.visibility >= 0.5) & ~gt.ignore]
            people += len(wanted)
            for name, detector in detectors.items():
                start, cpu_start = time.perf_counter(), time.process_time()
                result = detector.detect(frame)
                seconds[name] += time.perf_counter() - start
                cpu_seconds[name] += time.process_time() - cpu_start  # this process's threads only
                found[name] += _matches(wanted, result.boxes)
                detected[name] += len(result)
            plan = detectors["ground"].last_plan
            levels.append(len(plan) if plan is not None else None)
        costs = level_costs(detectors["ground"], recording.frame(picks[0]))
        scanned_hw = detectors["ground"].grey_input(recording.frame(picks[0])).shape
    return {
        "frames": len(picks), "people": people, "image": [frame.width, frame.height],
        "ground_levels": levels[0], "geometry": levels[0] is not None,
        "detectors": {name: {"frames_per_s": len(picks) / seconds[name],
                             "ms_per_frame": 1000 * seconds[name] / len(picks),
                             "cpu_ms_per_frame": 1000 * cpu_seconds[name] / len(picks),
                             "recall": found[name] / people if people else None,
                             "precision": found[name] / detected[name] if detected[name] else None,
                             "detections": detected[name]}
                      for name in DETECTORS},
        "speedup": seconds["full"] / seconds["ground"],
        "cpu_ratio": cpu_seconds["full"] / cpu_seconds["ground"],
        "ground_level_costs": costs,
        "ground_pixel_share": pixel_share(costs, scanned_hw, HogConfig().scale_step) if costs else None,
    }


def _default_recordings(folder: Path) -> dict[str, str]:
    from detta_studio.errors import DettaError
    from detta_studio.paths import SHARED_DATA
    from detta_studio.recording.importers import import_motchallenge
    from detta_studio.synthetic.sample import sample_recording

    recordings = {"synthetic-seed0": str(sample_recording(progress=False))}
    data = SHARED_DATA
    if not (data / "mot15" / "PETS09-S2L1").is_dir():
        raise DettaError(f"{data / 'mot15' / 'PETS09-S2L1'}: absent; pass recordings to benchmark instead")
    fetched = subprocess.run(["bash", str(data / "get_pets_video.sh")], capture_output=True, text=True, timeout=900)
    if fetched.returncode != 0:
        raise DettaError(f"PETS09-S2L1 video unavailable: {fetched.stderr.strip()}")
    pets = folder / "pets09-s2l1.mcap"
    import_motchallenge(data / "mot15" / "PETS09-S2L1", pets, video=fetched.stdout.strip().splitlines()[-1], progress=False)
    recordings["PETS09-S2L1"] = str(pets)
    return recordings


def run(args: argparse.Namespace) -> dict:
    import cv2

    with tempfile.TemporaryDirectory(prefix="detta-bench-hog-") as folder:
        recordings = ({Path(p).stem: p for p in args.recordings} if args.recordings
                      else _default_recordings(Path(folder)))
        results = {name: bench_recording(path, max(1, args.frames), args.upscale, args.height_tolerance, args.ground_step)
                   for name, path in recordings.items()}
    return {
        "recordings": results,
        "upscale": args.upscale,
        "height_tolerance": args.height_tolerance,
        "ground_scale_step": args.ground_step,
        "machine": f"{platform.machine()}, {cv2.getNumThreads()} OpenCV threads, OpenCV {cv2.__version__}, "
                   f"Python {platform.python_version()}",
    }


def format_table(result: dict) -> str:
    lines = [f"image upscale {result['upscale']:g}, ground-plane gate 1.4-2.1 m within a factor {result['height_tolerance']:.3g}, "
             f"ground scan pyramid step {result['ground_scale_step']:.4g}",
             f"{'recording':<18}{'detector':<10}{'frames/s':>10}{'ms/frame':>10}{'recall':>9}{'precision':>11}{'levels':>8}"]
    for name, figures in result["recordings"].items():
        for detector in DETECTORS:
            own = figures["detectors"][detector]
            levels = figures["ground_levels"] if detector == "ground" and figures["geometry"] else "all"
            lines.append(f"{name:<18}{detector:<10}{own['frames_per_s']:>10.2f}{own['ms_per_frame']:>10.1f}"
                         f"{100 * (own['recall'] or 0):>8.1f}%{100 * (own['precision'] or 0):>10.1f}%{levels!s:>8}")
        lines.append(f"{'':<18}ground / full: {figures['speedup']:.2f}x frames/s, {figures['cpu_ratio']:.2f}x less CPU time "
                     f"({figures['frames']} frames, {figures['people']} people)")
        costs = figures["ground_level_costs"]
        if costs:
            costliest = sorted(costs, key=lambda level: -level["ms"])[:3]
            lines.append(f"{'':<18}ground scan, first frame: {len(costs)} levels, "
                         f"{sum(level['window_rows'] for level in costs)} window rows, "
                         f"{100 * figures['ground_pixel_share']:.0f}% of the full scan's level pixels, "
                         f"{sum(level['ms'] for level in costs):.0f} ms one level after another; costliest: "
                         + ", ".join(f"scale {level['scale']:.2f} ({level['window_rows']} rows, {level['ms']:.0f} ms)"
                                     for level in costliest))
    return "\n".join(lines)
