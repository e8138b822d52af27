"""The demo's tracking figure: a few frames with ground-truth boxes (dashed) and tracks (solid, one colour per id),
and the scores against the ground truth."""

from __future__ import annotations

import os

import numpy as np

from detta_studio.recording.reader import Recording
from detta_studio.runs.tracking import TrackingRun
from detta_studio.types import GroundTruth


def tracking_figure(recording: Recording, run: TrackingRun, truth: dict[int, GroundTruth], scores: dict, path: str | os.PathLike,
                    title: str, panels: int = 4) -> None:
    """Writes a PNG with ``panels`` evenly spaced frames of ``recording`` and the combined scores (atomically)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    from detta_studio.files import atomic_output

    indices = np.linspace(0, len(recording) - 1, panels + 2).round().astype(int)[1:-1]
    colours = plt.get_cmap("tab10")
    figure, axes = plt.subplots(1, panels, figsize=(4.2 * panels, 4.2 * recording.info.height / recording.info.width + 1.0))
    for axis, index in zip(np.atleast_1d(axes), indices):
        axis.imshow(recording.frame(int(index)).rgb)
        frame_truth = truth.get(int(index))
        if frame_truth is not None:
            for box in frame_truth.tracks.boxes[~frame_truth.ignore]:
                axis.add_patch(Rectangle(box[:2], box[2], box[3], fill=False, linestyle="--", linewidth=1, edgecolor="white"))
        tracks = run.tracks.get(int(index))
        if tracks is not None:
            for track_id, box in zip(tracks.ids, tracks.boxes):
                colour = colours(int(track_id) % 10)
                axis.add_patch(Rectangle(box[:2], box[2], box[3], fill=False, linewidth=2, edgecolor=colour))
                axis.text(box[0], box[1] - 3, str(int(track_id)), color=colour, fontsize=9, weight="bold")
        axis.set_title(f"frame {int(index)}", fontsize=9)
        axis.axis("off")
    combined = scores["combined"]
    figure.suptitle(f"{title}: MOTA {combined['MOTA']:.1f} %, IDF1 {combined['IDF1']:.1f} %, HOTA {combined['HOTA']:.1f} %, "
                    f"IDS {combined['IDS']}, FP {combined['FP']}, FN {combined['FN']}   (dashed: ground truth)", fontsize=10)
    figure.tight_layout()
    with atomic_output(path) as temporary:
        figure.savefig(temporary, format="png", dpi=90)
    plt.close(figure)
