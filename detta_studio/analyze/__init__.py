"""Person analysis modules: per-track attributes from the crops of one frame.

Every module has one verb, ``analyze(frame, tracks)``, called by the pipeline for the subset of tracks scheduled in
this frame (free-flight mode skips the others). It cuts all crops of the frame at once and runs them through the
model in one batched forward pass, and returns one record whose rows are the given tracks that could be analysed,
in their given order. A track whose crop cannot be cut (box outside the image, too small once clipped, not finite)
has no row; the reason is in ``module.last_skipped`` (track id → text) until the next call. Modules never raise on
odd boxes.

Each module keeps its cost in ``module.cost`` (:class:`AnalysisCost`: seconds per call and per crop).

Registries (what the CLI flags choose from): :data:`HEAD_MODULES`, :data:`SKELETON_MODULES`, name → factory taking a
``dict`` of options (the fields of that module's config dataclass); :func:`make_head_module` /
:func:`make_skeleton_module` build one by name. Example::

    from detta_studio.analyze import make_head_module, make_skeleton_module
    head = make_head_module("biternion", {})       # shipped weights, OpenVINO bfloat16 (or ONNX Runtime)
    skeleton = make_skeleton_module("mediapipe", {})
    yaw = head.analyze(frame, tracks)          # HeadOrientation, rows = analysable tracks
    joints = skeleton.analyze(frame, tracks)   # Skeleton
    print(head.cost.per_crop_s, head.last_skipped)
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Protocol

from detta_studio.analyze.crops import CropBatch
from detta_studio.errors import DettaError
from detta_studio.registry import Registry
from detta_studio.types import Frame, HeadOrientation, Skeleton, Tracks


@dataclass
class AnalysisCost:
    """Time spent by one module instance, summed since it was created (or :meth:`reset`).

    ``calls``: analyze() calls; ``crops``: crops analysed; ``seconds``: wall time inside analyze();
    ``last_call_s`` / ``last_crops``: the most recent call.
    """

    calls: int = 0
    crops: int = 0
    seconds: float = 0.0
    last_call_s: float = 0.0
    last_crops: int = 0

    @property
    def per_call_s(self) -> float:
        """Mean seconds per analyze() call (0 before the first call)."""
        return self.seconds / self.calls if self.calls else 0.0

    @property
    def per_crop_s(self) -> float:
        """Mean seconds per analysed crop, over calls that had crops (0 before the first crop)."""
        return self.seconds / self.crops if self.crops else 0.0

    def add(self, seconds: float, crops: int) -> None:
        self.calls += 1
        self.crops += int(crops)
        self.seconds += float(seconds)
        self.last_call_s = float(seconds)
        self.last_crops = int(crops)

    def reset(self) -> None:
        self.calls = self.crops = self.last_crops = 0
        self.seconds = self.last_call_s = 0.0

    def to_json(self) -> dict:
        return {"calls": self.calls, "crops": self.crops, "seconds": self.seconds,
                "per_call_s": self.per_call_s, "per_crop_s": self.per_crop_s}


class AnalysisModule(Protocol):
    """What the pipeline calls. ``attribute`` is ``"head"`` or ``"skeleton"``; ``name`` e.g. ``"head.openvino"``."""

    name: str
    attribute: str
    cost: AnalysisCost
    last_skipped: dict[int, str]

    def analyze(self, frame: Frame, tracks: Tracks) -> HeadOrientation | Skeleton:
        """Observations for the analysable rows of ``tracks`` (in their order); reasons for the rest in
        ``last_skipped``."""
        ...

    def crops(self, frame: Frame, tracks: Tracks) -> CropBatch:
        """The crops analyze() would cut for ``tracks`` (for inspection and benchmarks)."""
        ...


class Timer:
    """Context manager measuring wall time (s) into ``seconds``."""

    def __enter__(self) -> Timer:
        self._start = time.perf_counter()
        self.seconds = 0.0
        return self

    def __exit__(self, *exc: object) -> None:
        self.seconds = time.perf_counter() - self._start


def _head_biternion(options: dict) -> AnalysisModule:
    from detta_studio.analyze.head import BiternionConfig, BiternionHead

    return BiternionHead(_config(BiternionConfig, options, "biternion"))


def _skeleton_mediapipe(options: dict) -> AnalysisModule:
    from detta_studio.analyze.mediapipe_pose import MediapipeConfig, MediapipeSkeleton

    return MediapipeSkeleton(_config(MediapipeConfig, options, "mediapipe"))


def _skeleton_blazepose(options: dict) -> AnalysisModule:
    from detta_studio.analyze.blazepose import BlazePoseConfig, BlazePoseSkeleton

    return BlazePoseSkeleton(_config(BlazePoseConfig, options, "blazepose"))


def _skeleton_tinypose(options: dict) -> AnalysisModule:
    from detta_studio.analyze.tinypose import TinyPoseConfig, TinyPoseSkeleton

    return TinyPoseSkeleton(_config(TinyPoseConfig, options, "tinypose"))


def _skeleton_googlenet(options: dict) -> AnalysisModule:
    from detta_studio.analyze.googlenet import GoogLeNetConfig, GoogLeNetSkeleton

    return GoogLeNetSkeleton(_config(GoogLeNetConfig, options, "googlenet"))


def _config(cls: type, options: dict, name: str):
    """Builds a config dataclass from a dict, naming unknown keys in the error."""
    known = set(cls.__dataclass_fields__)
    unknown = sorted(set(options) - known)
    if unknown:
        raise DettaError(f"module {name}: unknown option(s) {', '.join(unknown)} (known: {', '.join(sorted(known))})")
    return cls(**options)


HEAD_MODULES: Registry[AnalysisModule] = Registry("head module", dict, {"biternion": _head_biternion})
"""Head-orientation module name → factory(options). ``biternion`` options: see :class:`head.BiternionConfig`
(``weights``, ``backend`` = ``torch`` | ``onnx`` | ``openvino``, ``precision``, ``threads``, ``min_crop_px``)."""

SKELETON_MODULES: Registry[AnalysisModule] = Registry("skeleton module", dict, {
    "mediapipe": _skeleton_mediapipe,
    "blazepose": _skeleton_blazepose,
    "tinypose": _skeleton_tinypose,
    "googlenet": _skeleton_googlenet,
})
"""Skeleton module name → factory(options): ``mediapipe`` (bundled BlazePose through mediapipe's pose graph, one
crop at a time, works offline, see :class:`mediapipe_pose.MediapipeConfig`), ``blazepose`` (the same bundled
landmark model run directly on the crops, bfloat16 or float32, see :class:`blazepose.BlazePoseConfig`),
``tinypose`` (a small net distilled here from ``blazepose``, shipped weights, batched, see
:class:`tinypose.TinyPoseConfig`), ``googlenet`` (the paper's heatmap net, needs weights from ``detta train skeleton``, see :class:`googlenet.GoogLeNetConfig`)."""


THREADED_MODULES = frozenset({"biternion", "blazepose", "tinypose", "googlenet"})
"""The modules whose options take ``threads``: the intra-op threads of their inference backend (ONNX Runtime,
OpenVINO or torch). ``mediapipe`` has no such option (its graph runs one crop after the other, one inference
thread: one core, measured)."""


DEFAULT_SKELETON_MODULE = "blazepose"
"""The skeleton module of runs, evaluations and benchmarks unless told otherwise (README: why this one)."""


def make_head_module(name: str, config: dict | None = None) -> AnalysisModule:
    """A head-orientation module by registry name; raises DettaError for an unknown name or option."""
    return HEAD_MODULES.make(name, dict(config or {}))


def make_skeleton_module(name: str, config: dict | None = None) -> AnalysisModule:
    """A skeleton module by registry name; raises DettaError for an unknown name or option."""
    return SKELETON_MODULES.make(name, dict(config or {}))
