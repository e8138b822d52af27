"""Detect and track people in a recording; write the tracks as MOTChallenge text and/or a results MCAP.

Prints frames, tracks and time per stage; when the recording has ground truth, also its MOT scores.
Examples:
  detta track /tmp/tud.mcap --detector replay --tracker online --out /tmp/tud-tracks.txt
  detta track recordings/synthetic-seed0.mcap --detector depth,hog --tracker mdl --results /tmp/results.mcap
"""

from __future__ import annotations

import argparse
import sys


DETECTOR_NAMES = ("hog", "depth", "replay")
"""The names of :data:`detta_studio.detect.DETECTORS` and :data:`detta_studio.track.TRACKERS`, for the help text
(written out so that ``detta --help`` imports neither; a test checks they agree)."""
TRACKER_NAMES = ("mdl", "online")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recording", help="MCAP recording")
    parser.add_argument("--detector", help=f"detector name, or comma-separated names fused with NMS ({', '.join(DETECTOR_NAMES)}; "
                        "default: as detta run, from the recording's channels)")
    parser.add_argument("--tracker", default="online", help=f"tracker ({', '.join(TRACKER_NAMES)}; default online)")
    parser.add_argument("--min-score", type=float, help="replay: drop stored detections below this score")
    parser.add_argument("--out", help="write the tracks here in MOTChallenge format (frame,id,left,top,width,height,1,-1,-1,-1)")
    parser.add_argument("--results", help="write a results MCAP (frames, detections, tracks, annotations) here")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    import dataclasses

    from detta_studio.detect import DetectionConfig, ReplayConfig
    from detta_studio.evaluate import mot
    from detta_studio.files import check_outputs
    from detta_studio.pipeline_options import default_detector
    from detta_studio.recording import motchallenge
    from detta_studio.recording.reader import Recording
    from detta_studio.recording.results import McapResultsSink
    from detta_studio.track import TrackingConfig
    from detta_studio.runs.tracking import track_recording

    check_outputs({"--out": args.out, "--results": args.results}, [args.recording])
    detection_config = DetectionConfig()
    if args.min_score is not None:
        detection_config = dataclasses.replace(detection_config, replay=ReplayConfig(min_score=args.min_score))
    tracking_config = TrackingConfig()
    with Recording(args.recording) as recording:
        detector = args.detector
        if detector is None:
            detector, why = default_detector(recording)
            print(f"detector: {detector} ({why}; choose another with --detector)")
        config = {"detector": detector, "tracker": args.tracker, "detection": dataclasses.asdict(detection_config),
                  "tracking": dataclasses.asdict(tracking_config)}
        if recording.timestamp_warning():
            print(f"detta track: warning: {recording.timestamp_warning()}", file=sys.stderr)
        if args.results:
            with McapResultsSink(args.results, recording, config) as sink:
                result = track_recording(recording, detector, args.tracker, detection_config, tracking_config, sink, not args.no_progress)
        else:
            result = track_recording(recording, detector, args.tracker, detection_config, tracking_config, None, not args.no_progress)
        truth = recording.ground_truth()
        frames = len(recording)
    if args.out:
        motchallenge.write_tracks(args.out, result.tracks)
    boxes = sum(len(t) for t in result.tracks.values())
    print(f"{frames} frames, {sum(len(d) for d in result.detections.values())} detections, {boxes} track boxes, "
          f"{result.track_ids} track ids")
    for stage, seconds in result.seconds.items():
        print(f"{stage}: {seconds:.3f} s ({frames / seconds:.0f} frames/s)" if seconds > 0 else f"{stage}: 0 s")
    if truth:
        scores = mot.evaluate({recording_name(args.recording): (truth, result.tracks, frames)})
        print(mot.format_table(scores))
    for path in (args.out, args.results):
        if path:
            print(f"wrote {path}")
    return 0


def recording_name(path: str) -> str:
    from pathlib import Path

    return Path(path).stem
