"""How well filling between keyframes recovers the frames in between, per interpolation method.

Keyframes are every s-th frame of each track of a recording's exact ground truth (default: the synthetic scene,
rendered if missing); the frames between are filled by each method of :data:`annotator.interpolate.INTERPOLATORS`
and compared with the truth: mean absolute box error (px, over x, y, w, h), mean head-yaw error (degrees) and mean
joint error (px, joints labelled in both). The same keyframes for every method, in one run.
Examples:
  detta bench interpolation --json /tmp/interpolation.json
  detta bench interpolation recordings/synthetic-seed1.mcap --strides 2 5
"""

from __future__ import annotations

import argparse

import numpy as np


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recording", nargs="?", help="MCAP with ground truth (default: the synthetic sample)")
    parser.add_argument("--strides", type=int, nargs="+", default=[3, 5, 10], help="keyframe every s-th frame (default 3 5 10)")


def _errors(rows_by_track: dict, times_s: np.ndarray, method: str, stride: int) -> dict:
    from annotator.interpolate import fill

    box, yaw, joint = [], [], []
    for rows in rows_by_track.values():
        truth = {r.frame: r for r in rows}
        first = rows[0].frame
        for filled in fill([r for r in rows if (r.frame - first) % stride == 0], method, times_s):
            true = truth.get(filled.frame)
            if true is None:  # the track is not in that frame
                continue
            box.append(np.abs(np.subtract(filled.box, true.box)).mean())
            if filled.head_yaw_deg is not None and true.head_yaw_deg is not None:
                yaw.append(abs((filled.head_yaw_deg - true.head_yaw_deg + 180.0) % 360.0 - 180.0))
            if filled.joints is not None and true.joints is not None:
                a, b = np.array(filled.joints), np.array(true.joints)
                both = (a[:, 2] > 0) & (b[:, 2] > 0)
                joint += np.linalg.norm(a[both, :2] - b[both, :2], axis=1).tolist()
    mean = lambda values: float(np.mean(values)) if values else None  # noqa: E731
    return {"box_px": mean(box), "yaw_deg": mean(yaw), "joint_px": mean(joint), "filled_frames": len(box)}


def run(args: argparse.Namespace) -> dict:
    from annotator.interpolate import INTERPOLATORS
    from annotator.prefill import ground_truth_rows
    from detta_studio.errors import DettaError
    from detta_studio.recording.reader import Recording
    from detta_studio.synthetic.sample import sample_recording

    path = args.recording or str(sample_recording())
    with Recording(path) as recording:
        rows = ground_truth_rows(recording)
        times_s = (recording.timestamps_ns - recording.timestamps_ns[0]) / 1e9
    if not rows:
        raise DettaError(f"{path}: no ground truth to take keyframes from")
    by_track: dict = {}
    for row in sorted(rows, key=lambda r: (r.track_id, r.frame)):
        by_track.setdefault(row.track_id, []).append(row)
    return {
        "recording": path,
        "tracks": len(by_track),
        "strides": {str(s): {m: _errors(by_track, times_s, m, s) for m in INTERPOLATORS} for s in args.strides},
    }


def format_table(result: dict) -> str:
    lines = [f"{result['recording']}: {result['tracks']} tracks; keyframes every s-th frame, error of the frames between",
             f"{'stride':>6} {'method':<8} {'box px':>8} {'yaw deg':>8} {'joint px':>9} {'frames':>7}"]
    show = lambda v: f"{v:.2f}" if v is not None else "–"  # noqa: E731
    for stride, methods in result["strides"].items():
        for method, e in methods.items():
            lines.append(f"{stride:>6} {method:<8} {show(e['box_px']):>8} {show(e['yaw_deg']):>8} {show(e['joint_px']):>9} {e['filled_frames']:>7}")
    return "\n".join(lines)
