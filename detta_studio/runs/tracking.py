"""Detection and tracking over a whole recording: what ``detta track`` and the demo run."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from detta_studio.detect import DetectionConfig, make_detector
from detta_studio.recording.reader import Recording
from detta_studio.track import TrackingConfig, make_tracker
from detta_studio.types import Detections, FrameResult, Tracks


@dataclass
class TrackingRun:
    """Tracks and detections by 0-based frame index, and seconds spent in each stage over the whole run."""

    tracks: dict[int, Tracks] = field(default_factory=dict)
    detections: dict[int, Detections] = field(default_factory=dict)
    seconds: dict[str, float] = field(default_factory=lambda: {"detect": 0.0, "track": 0.0})

    @property
    def track_ids(self) -> int:
        """Number of distinct track ids."""
        return len({int(i) for tracks in self.tracks.values() for i in tracks.ids})


def track_recording(
    recording: Recording,
    detector: str,
    tracker: str,
    detection_config: DetectionConfig | None = None,
    tracking_config: TrackingConfig | None = None,
    sink=None,
    progress: bool = True,
) -> TrackingRun:
    """Runs ``detector`` (a name or comma-separated names) and ``tracker`` over every frame of ``recording``.

    ``sink``: optional object with ``write(FrameResult)`` (e.g. the results MCAP), called once per frame with the
    frame's ground truth when the recording has some.
    """
    from detta_studio.progress import progress as progress_bar

    detect = make_detector(detector, recording, detection_config)
    track = make_tracker(tracker, tracking_config)
    needs_depth = "depth" in [name.strip() for name in detector.split(",")]
    truth = recording.ground_truth() if sink is not None else {}
    run = TrackingRun()
    for frame in progress_bar(recording.frames(depth=needs_depth), desc="track", total=len(recording), enabled=progress):
        start = time.perf_counter()
        detections = detect.detect(frame)
        middle = time.perf_counter()
        tracks = track.update(detections, frame.timestamp_ns, frame)
        run.seconds["detect"] += middle - start
        run.seconds["track"] += time.perf_counter() - middle
        run.detections[frame.index] = detections
        run.tracks[frame.index] = tracks
        if sink is not None:
            sink.write(FrameResult(frame, detections, tracks, ground_truth=truth.get(frame.index),
                                   timings_s={"detect": middle - start, "track": time.perf_counter() - middle}))
    return run
