"""``replay``: detections stored in the recording (``/detta/public_detections``, e.g. imported from a MOTChallenge
``det.txt``), looked up by the frame's index and filtered by score."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from detta_studio.errors import DettaError
from detta_studio.types import Detections, Frame

if TYPE_CHECKING:
    from detta_studio.detect import DetectorInputs


@dataclass(frozen=True)
class ReplayConfig:
    """``min_score``: stored detections below this score are dropped (on the file's own scale); None keeps them all,
    whatever the scale (DPM-style ``det.txt`` files have negative scores; the trackers use score ranks)."""

    min_score: float | None = None


class ReplayDetector:
    """Replays detections by frame index; frames without stored detections have none."""

    def __init__(self, detections_by_frame: dict[int, Detections], config: ReplayConfig | None = None) -> None:
        self.config = config or ReplayConfig()
        minimum = -np.inf if self.config.min_score is None else self.config.min_score
        self._by_frame = {index: Detections(d.boxes[d.scores >= minimum], d.scores[d.scores >= minimum], "replay")
                          for index, d in detections_by_frame.items()}

    @classmethod
    def from_inputs(cls, inputs: DetectorInputs | None, config: ReplayConfig | None = None) -> ReplayDetector:
        """Replays ``inputs.stored_detections()``; DettaError without inputs (or, from them, without detections)."""
        if inputs is None:
            raise DettaError("the replay detector needs a recording with /detta/public_detections")
        return cls(inputs.stored_detections(), config)

    def detect(self, frame: Frame) -> Detections:
        found = self._by_frame.get(frame.index)
        return found if found is not None else Detections(np.zeros((0, 4)), np.zeros(0), "replay")
