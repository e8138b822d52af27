"""The inputs of ``detta bench tracking``: MOTChallenge sequences, and the variants ``--robustness`` runs on.

A variant changes what a tracker sees, never the scoring: every variant is scored against the sequence's ground
truth (subsampled alike where frames are dropped).

| variant | input |
|---|---|
| ``public`` | the public detections as they are |
| ``fps/2``, ``fps/4`` | every 2nd / 4th frame only (timestamps kept, so Δt doubles / quadruples) |
| ``score^2``, ``sqrt-score``, ``half-score``, ``rank-score`` | scores remapped monotonically: s², √s, 0.5·s, and each score's rank among all of the sequence's scores mapped to (0, 1] (ties share a rank) |
| ``thinned`` | 10 % of the detections dropped at random |
| ``jittered`` | box left/top/width/height each moved by up to ±5 % of the box's width (x, width) or height (y, height), uniformly |
| ``hog`` | the project's ``hog`` detector on the frames instead of the public detections, on the sequences that have frames (TUD-Campus's ``img1/``, PETS09-S2L1's video) |

In every variant, trackers that use pixels get the frames of the sequences that have them, decoded from the bytes
an imported recording stores (:func:`detta_studio.recording.importers.motchallenge_images`: ``img1/`` JPEG files as
they are, a video's frames JPEG-encoded) the way a pipeline run decodes them, so ``detta bench tracking`` tracks
what ``detta run`` / ``detta batch`` track on the imported sequence.

Random variants are seeded per sequence (the same input on every run). HOG detections are computed once per
sequence and detector configuration and cached under ``recordings/cache/hog/``.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
import zlib
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from detta_studio.errors import DettaError
from detta_studio.types import Detections, GroundTruth

VARIANTS = ("public", "fps/2", "fps/4", "score^2", "sqrt-score", "half-score", "rank-score", "thinned", "jittered", "hog")
THIN_FRACTION = 0.1
JITTER_FRACTION = 0.05
SEED = 14


@dataclass(frozen=True)
class BenchSequence:
    """What one tracker run gets: T frames of detections with their timestamps, and the ground truth to score
    against (by 0-based input frame). ``fps``: the input's frame rate (given to peers that count in frames).
    ``images``: None, or a function returning a fresh iterator over the T frames as RGB uint8 (H, W, 3) arrays."""

    name: str
    fps: float
    timestamps_ns: np.ndarray
    detections: list[Detections]
    ground_truth: dict[int, GroundTruth]
    images: Callable[[], Iterator[np.ndarray]] | None = None

    def first_frames(self, count: int) -> BenchSequence:
        """The first ``count`` frames only (ground truth alike)."""
        images = None
        if self.images is not None:
            source = self.images

            def images() -> Iterator[np.ndarray]:
                return itertools.islice(source(), count)

        return BenchSequence(self.name, self.fps, self.timestamps_ns[:count], self.detections[:count],
                             {t: g for t, g in self.ground_truth.items() if t < count}, images)


@dataclass(frozen=True)
class SourceSequence:
    """A MOTChallenge sequence with ground truth as read from disk."""

    folder: Path
    name: str
    fps: float
    length: int
    detections: dict[int, Detections]
    ground_truth: dict[int, GroundTruth]
    images: Callable[[], Iterator[np.ndarray]] | None = None

    def bench_sequence(self) -> BenchSequence:
        """The sequence as it is (public detections, every frame, its images where it has them)."""
        return BenchSequence(self.name, self.fps, _timestamps(self.length, self.fps),
                             [self.detections.get(t, Detections.empty("public")) for t in range(self.length)],
                             self.ground_truth, self.images)


def _timestamps(frames: int, fps: float) -> np.ndarray:
    return np.round(np.arange(frames) * 1e9 / fps).astype(np.int64)


def load_sequences(data: str | os.PathLike, seqs: str | None, gt_root: str | None,
                   pets_video: str | None = None) -> list[SourceSequence]:
    """The sequences under ``data`` (``seqs``: comma-separated names) that have ground truth, with their frames
    where they have them (:func:`image_source`); DettaError if none."""
    from detta_studio.recording import motchallenge

    folders = motchallenge.find_sequences(data, [s.strip() for s in seqs.split(",")] if seqs else None)
    result = []
    for folder in folders:
        sequence = motchallenge.read_sequence(folder, gt_root)
        if sequence.ground_truth is not None:
            result.append(SourceSequence(folder, sequence.info.name, sequence.info.fps, sequence.info.length,
                                         sequence.detections, sequence.ground_truth,
                                         image_source(folder, sequence.info.name, pets_video)))
    if not result:
        raise DettaError(f"{data}: no sequence with gt/gt.txt" + (f" (gt root {gt_root})" if gt_root else ""))
    return result


def _rng(sequence: SourceSequence, variant: str) -> np.random.Generator:
    return np.random.default_rng([SEED, zlib.crc32(f"{sequence.name}/{variant}".encode())])


def subsampled(sequence: BenchSequence, step: int) -> BenchSequence:
    """Every ``step``-th frame (0, step, 2·step, …) with its original timestamp; ground truth renumbered alike."""
    kept = range(0, len(sequence.detections), step)
    truth = {i: sequence.ground_truth[t] for i, t in enumerate(kept) if t in sequence.ground_truth}
    images = None
    if sequence.images is not None:
        source = sequence.images

        def images() -> Iterator[np.ndarray]:
            for t, image in enumerate(source()):
                if t % step == 0:
                    yield image

    return BenchSequence(sequence.name, sequence.fps / step, sequence.timestamps_ns[::step],
                         [sequence.detections[t] for t in kept], truth, images)


def with_detections(sequence: BenchSequence, detections: list[Detections]) -> BenchSequence:
    return BenchSequence(sequence.name, sequence.fps, sequence.timestamps_ns, detections, sequence.ground_truth, sequence.images)


def remapped(sequence: BenchSequence, remap: Callable[[np.ndarray], np.ndarray]) -> BenchSequence:
    """The same boxes with scores ``remap(all scores of the sequence)`` (applied to the concatenation, so a remap
    may depend on the whole sequence, e.g. ranks)."""
    counts = [len(d) for d in sequence.detections]
    if sum(counts) == 0:
        return sequence
    scores = remap(np.concatenate([d.scores for d in sequence.detections]))
    pieces = np.split(scores, np.cumsum(counts)[:-1])
    return with_detections(sequence, [Detections(d.boxes, s, d.source) for d, s in zip(sequence.detections, pieces)])


def rank_uniform(scores: np.ndarray) -> np.ndarray:
    """Each score's rank among ``scores`` divided by their number, in (0, 1]; equal scores share the highest rank."""
    ordered = np.sort(scores)
    return np.searchsorted(ordered, scores, side="right") / len(scores)


def thinned(sequence: BenchSequence, rng: np.random.Generator) -> BenchSequence:
    """Each detection dropped with probability :data:`THIN_FRACTION`."""
    kept = []
    for d in sequence.detections:
        keep = rng.random(len(d)) >= THIN_FRACTION
        kept.append(Detections(d.boxes[keep], d.scores[keep], d.source))
    return with_detections(sequence, kept)


def jittered(sequence: BenchSequence, rng: np.random.Generator) -> BenchSequence:
    """Every box coordinate moved uniformly by up to ±:data:`JITTER_FRACTION` of the box's width or height."""
    moved = []
    for d in sequence.detections:
        scale = np.concatenate([d.boxes[:, 2:3], d.boxes[:, 3:4], d.boxes[:, 2:3], d.boxes[:, 3:4]], axis=1)
        moved.append(Detections(d.boxes + rng.uniform(-JITTER_FRACTION, JITTER_FRACTION, d.boxes.shape) * scale, d.scores, d.source))
    return with_detections(sequence, moved)


def image_source(folder: Path, name: str, pets_video: str | None) -> Callable[[], Iterator[np.ndarray]] | None:
    """The frames of the sequence in ``folder`` (RGB, as a pipeline run over the imported sequence decodes them):
    from its image folder or, for PETS09-S2L1, its video (``pets_video``, default what
    ``../shared/data/get_pets_video.sh`` fetched, ``~/.cache/detta/pets09/vtest.avi``); None when absent."""
    from detta_studio.recording.importers import motchallenge_images
    from detta_studio.recording.reader import decode_compressed

    video = None
    if not (folder / "img1").is_dir():
        if name != "PETS09-S2L1":
            return None
        video = Path(pets_video) if pets_video else Path.home() / ".cache" / "detta" / "pets09" / "vtest.avi"
        if not video.is_file():
            return None

    encoded: list[bytes] = []  # the encoded frames, read (and for a video, encoded) on the first call only

    def frames() -> Iterator[np.ndarray]:
        if not encoded:
            encoded.extend(data for data, _ in motchallenge_images(folder, video))
        return (decode_compressed(data) for data in encoded)

    return frames


def hog_detections(sequence: SourceSequence, images: Callable[[], Iterator[np.ndarray]], progress_enabled: bool) -> list[Detections]:
    """The ``hog`` detector (default configuration, no camera geometry) on every frame, cached on disk."""
    from detta_studio.detect.hog import HogConfig, HogDetector
    from detta_studio.files import atomic_output
    from detta_studio.paths import RECORDINGS_DIR
    from detta_studio.progress import progress
    from detta_studio.types import Frame

    config = HogConfig()
    key = hashlib.sha1(json.dumps([sequence.name, sequence.length, "imported frames", asdict(config)], sort_keys=True).encode()).hexdigest()[:12]
    cache = RECORDINGS_DIR / "cache" / "hog" / f"{sequence.name}-{key}.npz"
    if cache.is_file():
        with np.load(cache) as stored:
            counts, boxes, scores = stored["counts"], stored["boxes"], stored["scores"]
    else:
        detector = HogDetector(config)
        found = [detector.detect(Frame(0, t, image))
                 for t, image in progress(enumerate(images()), desc=f"hog {sequence.name}", total=sequence.length, enabled=progress_enabled)]
        counts = np.array([len(d) for d in found], np.int64)
        boxes = np.concatenate([d.boxes for d in found]) if found else np.zeros((0, 4))
        scores = np.concatenate([d.scores for d in found]) if found else np.zeros(0)
        with atomic_output(cache) as temporary, open(temporary, "wb") as file:
            np.savez(file, counts=counts, boxes=boxes, scores=scores)
    split = np.cumsum(counts)[:-1]
    return [Detections(b, s, "hog") for b, s in zip(np.split(boxes, split), np.split(scores, split))]


REMAPS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "score^2": np.square,
    "sqrt-score": np.sqrt,
    "half-score": lambda s: 0.5 * s,
    "rank-score": rank_uniform,
}


def make_variants(sequences: list[SourceSequence], names: list[str] | None, progress_enabled: bool) -> Iterator[tuple[str, list[BenchSequence]]]:
    """(variant name, its inputs) for the chosen variants (default all), in :data:`VARIANTS` order; DettaError for
    an unknown name or for ``hog`` when no chosen sequence has frames."""
    unknown = [n for n in names or () if n not in VARIANTS]
    if unknown:
        raise DettaError(f"--variants: unknown {', '.join(unknown)} (choose from {', '.join(VARIANTS)})")
    chosen = [v for v in VARIANTS if names is None or v in names]
    if "hog" in chosen and not any(s.images for s in sequences):
        raise DettaError("--variants hog: none of the chosen sequences has frames (TUD-Campus img1/, PETS09-S2L1's video)")
    for variant in chosen:
        if variant == "hog":
            inputs = []
            for s in sequences:
                if s.images is not None:
                    inputs.append(with_detections(s.bench_sequence(), hog_detections(s, s.images, progress_enabled)))
            yield variant, inputs
            continue
        inputs = []
        for s in sequences:
            base = s.bench_sequence()
            if variant == "public":
                inputs.append(base)
            elif variant.startswith("fps/"):
                inputs.append(subsampled(base, int(variant.split("/")[1])))
            elif variant in REMAPS:
                inputs.append(remapped(base, REMAPS[variant]))
            elif variant == "thinned":
                inputs.append(thinned(base, _rng(s, variant)))
            elif variant == "jittered":
                inputs.append(jittered(base, _rng(s, variant)))
        yield variant, inputs
