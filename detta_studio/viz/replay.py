"""Frame results read back from a file, for the viewers: a results MCAP gives the pipeline's output, a plain
recording gives its frames and ground truth only."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

from detta_studio.progress import progress
from detta_studio.recording.reader import Recording
from detta_studio.recording.results import StoredResults, is_results_file, read_results
from detta_studio.types import Detections, FrameResult, Tracks
from detta_studio.viz.options import RerunOutput


@contextlib.contextmanager
def frame_results(path: str | os.PathLike) -> Iterator[tuple[Iterator[FrameResult], int]]:
    """Opens ``path``; yields (an iterator of its frame results in order, the number of frames)."""
    with Recording(path) as recording:
        stored = read_results(recording) if is_results_file(recording) else None
        truth = recording.ground_truth() if stored is None else {}
        yield _results(recording, stored, truth), len(recording)


def _results(recording: Recording, stored: StoredResults | None, truth: dict) -> Iterator[FrameResult]:
    for frame in recording.frames():
        if stored is not None:
            yield stored.result(frame)
        else:
            yield FrameResult(frame, Detections.empty(), Tracks.empty(), ground_truth=truth.get(frame.index))


def show_in_rerun(path: str | os.PathLike, output: RerunOutput, show_progress: bool = True) -> None:
    """Logs every frame result of ``path`` to ``output`` (which then keeps serving if it serves)."""
    with frame_results(path) as (results, count), output:
        for result in progress(results, desc="rerun", total=count, enabled=show_progress):
            output.write(result)
