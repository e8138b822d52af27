"""Synthetic scene: render time, and how real its people look to real detectors (OpenCV HOG, MediaPipe Pose).

Example: ``detta bench synthetic --seed 0 --stride 3 --json /tmp/synthetic.json``.

* Render time: CPU seconds per frame of ``SyntheticScene.render`` over the frames used below.

* HOG: ``cv2.HOGDescriptor_getDefaultPeopleDetector``, ``detectMultiScale(winStride=(8, 8))`` on full frames. A GT
  person counts when it is at least 90 % visible, at least ``--min-height`` px tall and its box does not touch the
  image border; it is found when a detection overlaps its box with IoU > 0.5. HOG's boxes include the 64x128
  window's margin, so IoU is reported both for raw boxes and for boxes shrunk as OpenCV's ``peopledetect.py``
  sample draws them (15 % off each side, 5 % off top and bottom).
* MediaPipe Pose 0.10.21 (static image mode, model complexity 1, min detection confidence 0.3) on square crops
  centred on the same people's boxes, side 1.3 x the box's longer side, resized to 256 px: the share of crops with a
  pose, and the pixel distance (in the frame) between its shoulders, elbows, wrists and the visible GT joints: the
  median, and PCKh@0.5 (share within half the GT head size), also forgiving left/right swaps and by |head yaw|;
  and the median offset (x, y) of its joints from the GT joints in head sizes (a systematic bias would show).
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np

from detta_studio.geometry import iou_matrix
from detta_studio.synthetic import SceneConfig, SyntheticScene

# MediaPipe Pose landmark indices of the GT joints 2..7 (left/right shoulder, elbow, wrist: the person's own sides).
POSE_LANDMARKS = {2: 11, 3: 12, 4: 13, 5: 14, 6: 15, 7: 16}


def shrink_hog_boxes(boxes: np.ndarray) -> np.ndarray:
    """(N, 4) x, y, w, h → the person inside HOG's detection window (as OpenCV's peopledetect.py draws it)."""
    boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
    pad_w, pad_h = 0.15 * boxes[:, 2], 0.05 * boxes[:, 3]
    return np.column_stack([boxes[:, 0] + pad_w, boxes[:, 1] + pad_h, boxes[:, 2] - 2 * pad_w, boxes[:, 3] - 2 * pad_h])


def square_crop(rgb: np.ndarray, box: np.ndarray, padding: float = 0.3, size: int = 256) -> tuple[np.ndarray, float, float, float]:
    """A square crop centred on ``box`` (side (1 + padding) x its longer side; grey outside the image), resized to
    ``size``. Returns the crop and (x0, y0, scale) mapping crop pixels back: frame = x0 + crop / scale."""
    x, y, w, h = box
    side = (1.0 + padding) * max(w, h)
    x0, y0 = x + w / 2 - side / 2, y + h / 2 - side / 2
    scale = size / side
    affine = np.array([[scale, 0, -x0 * scale], [0, scale, -y0 * scale]])
    crop = cv2.warpAffine(rgb, affine, (size, size), flags=cv2.INTER_AREA, borderMode=cv2.BORDER_CONSTANT, borderValue=(128, 128, 128))
    return crop, x0, y0, scale


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seed", type=int, default=0, help="scene seed (default 0)")
    parser.add_argument("--stride", type=int, default=3, help="use every n-th frame of the default 300 (default 3)")
    parser.add_argument("--min-height", type=float, default=100.0, help="smallest person counted, px (default 100)")


def run(args: argparse.Namespace) -> dict:
    import mediapipe as mp  # imported late: slow, and prints a harmless protobuf warning

    from detta_studio.quiet import native_stderr_silenced

    config = SceneConfig(seed=args.seed)
    scene = SyntheticScene(config)
    hog = cv2.HOGDescriptor()
    hog.setSVMDetector(cv2.HOGDescriptor_getDefaultPeopleDetector())
    with native_stderr_silenced():  # the graph's start-up prints TFLite / absl lines from its own threads
        pose = mp.solutions.pose.Pose(static_image_mode=True, model_complexity=1, min_detection_confidence=0.3)
        pose.process(np.zeros((256, 256, 3), np.uint8))  # waits until every calculator has opened (and printed)
    landmarks_started = False  # the first pose found opens the landmark calculators, which print a warning line
    people = found_raw = found_shrunk = with_pose = 0
    hog_detections = 0
    # Per joint: (error px, error px forgiving a left/right swap, the person's head size px).
    errors: dict[int, list[tuple[float, float, float]]] = {j: [] for j in POSE_LANDMARKS}
    offsets: list[np.ndarray] = []  # MediaPipe minus GT, in head sizes, all six joints
    by_yaw: dict[int, list[bool]] = {b: [] for b in range(4)}  # PCKh@0.5 hits by |head yaw| in 45° bins
    render_seconds = 0.0
    for index in range(0, len(scene), args.stride):
        started = time.process_time()
        rendered = scene.render(index)
        render_seconds += time.process_time() - started
        rgb, truth = rendered.frame.rgb, rendered.ground_truth
        boxes = truth.tracks.boxes
        touching = (boxes[:, 0] <= 0) | (boxes[:, 1] <= 0) | (boxes[:, 0] + boxes[:, 2] >= config.width) | (boxes[:, 1] + boxes[:, 3] >= config.height)
        eligible = np.flatnonzero((truth.visibility >= 0.9) & (boxes[:, 3] >= args.min_height) & ~touching)
        if len(eligible) == 0:
            continue
        detections, _ = hog.detectMultiScale(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), winStride=(8, 8))
        detections = np.asarray(detections, np.float64).reshape(-1, 4)
        hog_detections += len(detections)
        people += len(eligible)
        if len(detections):
            found_raw += int(np.sum(iou_matrix(boxes[eligible], detections).max(axis=1) > 0.5))
            found_shrunk += int(np.sum(iou_matrix(boxes[eligible], shrink_hog_boxes(detections)).max(axis=1) > 0.5))
        for row in eligible:
            crop, x0, y0, scale = square_crop(rgb, boxes[row])
            if landmarks_started:
                result = pose.process(crop)
            else:
                with native_stderr_silenced():
                    result = pose.process(crop)
                landmarks_started = result.pose_landmarks is not None
            if result.pose_landmarks is None:
                continue
            with_pose += 1
            landmarks = result.pose_landmarks.landmark
            guesses = {j: np.array([x0 + landmarks[m].x * 256 / scale, y0 + landmarks[m].y * 256 / scale]) for j, m in POSE_LANDMARKS.items()}
            for joint in POSE_LANDMARKS:
                if truth.skeleton.visible[row, joint]:
                    target = truth.skeleton.joints_px[row, joint]
                    mirror = joint + 1 if joint % 2 == 0 else joint - 1  # the same joint on the other side
                    error = float(np.linalg.norm(guesses[joint] - target))
                    swapped = float(np.linalg.norm(guesses[mirror] - target))
                    errors[joint].append((error, min(error, swapped), float(truth.head_size_px[row])))
                    offsets.append((guesses[joint] - target) / truth.head_size_px[row])
                    by_yaw[min(int(abs(truth.head.yaw_rad[row]) // (np.pi / 4)), 3)].append(error < 0.5 * truth.head_size_px[row])
    names = {2: "left_shoulder", 3: "right_shoulder", 4: "left_elbow", 5: "right_elbow", 6: "left_wrist", 7: "right_wrist"}
    report = {
        "seed": args.seed,
        "frames": len(range(0, len(scene), args.stride)),
        "render_cpu_ms_per_frame": round(1000 * render_seconds / len(range(0, len(scene), args.stride)), 1),
        "people": people,
        "hog_detections": hog_detections,
        "hog_recall_iou50_raw_boxes": round(found_raw / max(people, 1), 3),
        "hog_recall_iou50_shrunk_boxes": round(found_shrunk / max(people, 1), 3),
        "mediapipe_pose_found": round(with_pose / max(people, 1), 3),
        "mediapipe_median_error_px": {names[j]: round(float(np.median(np.array(e)[:, 0])), 1) for j, e in errors.items() if e},
        "mediapipe_pckh50": {names[j]: round(float(np.mean(np.array(e)[:, 0] < 0.5 * np.array(e)[:, 2])), 3) for j, e in errors.items() if e},
        "mediapipe_pckh50_left_right_swaps_forgiven": {
            names[j]: round(float(np.mean(np.array(e)[:, 1] < 0.5 * np.array(e)[:, 2])), 3) for j, e in errors.items() if e
        },
        "mediapipe_pckh50_by_abs_yaw_deg": {f"{45 * b}-{45 * b + 45}": round(float(np.mean(v)), 3) if v else None for b, v in by_yaw.items()},
        "mediapipe_median_offset_head_sizes_xy": np.round(np.median(np.array(offsets), axis=0), 3).tolist() if offsets else None,
        "median_head_size_px": round(float(np.median([h for e in errors.values() for _, _, h in e])), 1),
    }
    return report


def format_table(report: dict) -> str:
    lines = [f"synthetic seed {report['seed']}: {report['frames']} frames, {report['people']} people counted, "
             f"render {report['render_cpu_ms_per_frame']} ms CPU per frame"]
    lines.append(f"HOG recall @IoU0.5: {report['hog_recall_iou50_shrunk_boxes']:.3f} (windows shrunk as peopledetect.py), "
                 f"{report['hog_recall_iou50_raw_boxes']:.3f} (raw windows)")
    lines.append(f"MediaPipe pose found in {report['mediapipe_pose_found']:.3f} of crops")
    for joint, error in report["mediapipe_median_error_px"].items():
        lines.append(f"  {joint:<15} median error {error:5.1f} px  PCKh@0.5 {report['mediapipe_pckh50'][joint]:.3f}")
    return "\n".join(lines)
