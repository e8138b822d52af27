"""Observation sets from recordings: the real analysis modules' stride-1 outputs, matched to ground truth.

:func:`results_observations` reads a results MCAP of ``detta run`` made at stride 1 (raw head and skeleton
observations of every track in every frame) and matches each frame's tracks to the ground truth by IoU.
:func:`recording_observations` makes that results MCAP first when needed — running the pipeline once, cached
under ``recordings/cache/`` keyed by the recording and the configuration — so evaluations and sweeps over the same
observations take seconds after the first run.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import replace
from pathlib import Path

import numpy as np

from detta_studio.errors import DettaError
from detta_studio.evaluate.freeflight import ObservationSet
from detta_studio.metrics import match_by_iou
from detta_studio.paths import RECORDINGS_DIR
from detta_studio.recording import channels
from detta_studio.types import JOINT_NAMES, index_of

CACHE_DIR = RECORDINGS_DIR / "cache"


def has_raw_observations(recording) -> bool:
    """True for a results MCAP with raw observations (tracks and a raw head or skeleton channel), not a plain recording."""
    return recording.has_topic(channels.TRACKS) and (recording.has_topic(channels.HEAD_RAW) or recording.has_topic(channels.SKELETON_RAW))


def results_observations(path: str | os.PathLike, min_iou: float = 0.5) -> ObservationSet:
    """The observation set of a stride-1 results MCAP with ground truth: P = the distinct track ids; a track's
    truth in a frame is the ground-truth person its box matches (IoU >= ``min_iou``), none when unmatched."""
    from detta_studio.recording.reader import Recording

    with Recording(path) as recording:
        if not has_raw_observations(recording):
            raise DettaError(f"{path}: not a results MCAP with raw observations (/detta/tracks and /detta/*/raw)")
        config = json.loads(recording.metadata.get(channels.METADATA_CONFIG, {}).get("json", "{}"))
        schedule = config.get("schedule", {})
        if schedule.get("head_stride", 1) != 1 or schedule.get("skeleton_stride", 1) != 1:
            raise DettaError(f"{path}: made with strides {schedule.get('head_stride')}/{schedule.get('skeleton_stride')}; "
                             "replaying free-flight needs the modules' stride-1 observations")
        truth = recording.ground_truth()
        if not truth:
            raise DettaError(f"{path}: no ground truth (/detta/gt/...)")
        tracks = {int(m["frame"]): channels.decode_tracks(m) for m in recording.json_messages(channels.TRACKS)}
        heads = ({int(m["frame"]): channels.decode_head(m) for m in recording.json_messages(channels.HEAD_RAW)}
                 if recording.has_topic(channels.HEAD_RAW) else None)
        skeletons = ({int(m["frame"]): channels.decode_skeleton(m) for m in recording.json_messages(channels.SKELETON_RAW)}
                     if recording.has_topic(channels.SKELETON_RAW) else None)
        timestamps = recording.timestamps_ns.astype(np.float64) * 1e-9
        name = str(path)
    ids = np.unique(np.concatenate([t.ids for t in tracks.values()] or [np.zeros(0, np.int64)]))
    frames, count, n_joints = len(timestamps), len(ids), len(JOINT_NAMES)
    has_skeleton = skeletons is not None and any(t.skeleton is not None for t in truth.values())
    has_head = heads is not None and any(t.head is not None for t in truth.values())
    if not has_skeleton and not has_head:
        raise DettaError(f"{name}: no attribute with both raw observations and ground truth")
    alive = np.zeros((frames, count), bool)
    boxes = np.full((frames, count, 4), np.nan)
    arrays = {}
    if has_skeleton:
        arrays.update(truth_joints=np.full((frames, count, n_joints, 2), np.nan), truth_visible=np.zeros((frames, count, n_joints), bool),
                      head_size_px=np.full((frames, count), np.nan), raw_joints=np.full((frames, count, n_joints, 2), np.nan),
                      raw_visible=np.zeros((frames, count, n_joints), bool), raw_confidence=np.zeros((frames, count, n_joints)))
    if has_head:
        arrays.update(truth_yaw=np.full((frames, count), np.nan), raw_yaw=np.full((frames, count), np.nan),
                      raw_kappa=np.zeros((frames, count)))
    matched = 0
    for frame, frame_tracks in tracks.items():
        if frame >= frames or not len(frame_tracks):
            continue
        columns = np.searchsorted(ids, frame_tracks.ids)
        alive[frame, columns] = True
        boxes[frame, columns] = frame_tracks.boxes
        frame_truth = truth.get(frame)
        if frame_truth is not None:
            scored = ~frame_truth.ignore
            track_rows, truth_rows = match_by_iou(frame_tracks.boxes, frame_truth.tracks.boxes[scored], min_iou)
            truth_ids = frame_truth.tracks.ids[scored][truth_rows]
            matched += len(track_rows)
            _fill_truth(arrays, frame, columns[track_rows], truth_ids, frame_truth, has_skeleton, has_head)
        if has_skeleton and frame in skeletons and len(skeletons[frame]):
            raw = skeletons[frame]
            at = np.searchsorted(ids, raw.track_ids)
            arrays["raw_joints"][frame, at] = raw.joints_px
            arrays["raw_visible"][frame, at] = raw.visible
            arrays["raw_confidence"][frame, at] = raw.confidence
        if has_head and frame in heads and len(heads[frame]):
            raw = heads[frame]
            at = np.searchsorted(ids, raw.track_ids)
            arrays["raw_yaw"][frame, at] = raw.yaw_rad
            arrays["raw_kappa"][frame, at] = raw.confidence
    description = {"source": name, "tracks": count, "track_frames": int(alive.sum()), "matched_track_frames": matched,
                   "detector": config.get("detector"), "tracker": config.get("tracker"), "head": config.get("head"),
                   "skeleton": config.get("skeleton")}
    return ObservationSet(timestamps_s=timestamps - (timestamps[0] if frames else 0.0), alive=alive, description=description,
                          boxes_px=boxes, **arrays)


def _fill_truth(arrays: dict, frame: int, columns: np.ndarray, truth_ids: np.ndarray, truth, has_skeleton: bool, has_head: bool) -> None:
    """Copies the ground truth of the people ``truth_ids`` into the track ``columns`` of one frame."""
    if has_skeleton and truth.skeleton is not None and len(truth.skeleton):
        rows = index_of(truth.skeleton.track_ids, truth_ids)
        found = rows >= 0
        at, rows = columns[found], rows[found]
        arrays["truth_joints"][frame, at] = truth.skeleton.joints_px[rows]
        arrays["truth_visible"][frame, at] = truth.skeleton.visible[rows]
        if truth.head_size_px is not None:
            arrays["head_size_px"][frame, at] = truth.head_size_px[rows]
    if has_head and truth.head is not None and len(truth.head):
        rows = index_of(truth.head.track_ids, truth_ids)
        found = rows >= 0
        arrays["truth_yaw"][frame, columns[found]] = truth.head.yaw_rad[rows[found]]


def cache_path(recording_path: str | os.PathLike, config_json: dict, directory: Path = CACHE_DIR) -> Path:
    """Where the stride-1 results of ``recording_path`` under this configuration are cached: the name holds a hash
    of the recording (path, size, modification time) and the configuration."""
    stat = os.stat(recording_path)
    key = json.dumps({"recording": os.path.abspath(recording_path), "size": stat.st_size, "mtime_ns": stat.st_mtime_ns,
                      "config": config_json}, sort_keys=True)
    digest = hashlib.sha256(key.encode()).hexdigest()[:16]
    return Path(directory) / f"{Path(recording_path).stem}-{digest}.mcap"


def observation_cache_key(config) -> dict:
    """What the cached observations of a run under ``config`` (a PipelineConfig) depend on: its JSON and, for the
    ``blazepose`` skeleton module and the ``biternion`` head module, the precision (and the head's backend) they
    resolve to on this machine (their defaults depend on the CPU), so that a cache made at another precision or on
    another backend (e.g. before bfloat16 became the default) is not reused."""
    from detta_studio.analyze.openvino_cpu import resolved_precision

    key = config.to_json()
    if config.skeleton == "blazepose":
        key["skeleton_precision"] = resolved_precision("blazepose", config.skeleton_options.get("precision"))
    if config.head == "biternion":
        from detta_studio.analyze.head import resolved_backend

        key["head_backend"] = list(resolved_backend(config.head_options.get("backend"), config.head_options.get("precision")))
    return key


def recording_observations(recording_path: str | os.PathLike, config, progress: bool = True, stages=None,
                           directory: Path = CACHE_DIR) -> tuple[ObservationSet, Path, dict | None]:
    """(observation set, results path, stats of the stride-1 run or None when it came from the cache) for a
    recording with ground truth; ``recording_path`` may itself be a stride-1 results MCAP. ``config``: the
    :class:`~detta_studio.pipeline.PipelineConfig` whose modules make the observations (run at stride 1; its
    filter and schedule do not change the raw observations, so they are not part of the cache key)."""
    from detta_studio.pipeline import NO_MODULE, run_pipeline
    from detta_studio.recording.reader import Recording
    from detta_studio.recording.results import McapResultsSink

    with Recording(recording_path) as recording:
        if has_raw_observations(recording):
            return results_observations(recording_path), Path(recording_path), None
        if not recording.ground_truth():
            raise DettaError(f"{recording_path}: no ground truth (/detta/gt/...) to evaluate against")
        scorable = [topic for topic, module in ((channels.GT_HEAD, config.head), (channels.GT_SKELETON, config.skeleton))
                    if module != NO_MODULE and recording.has_topic(topic)]
        if not scorable:  # refused before the modules run over every frame
            raise DettaError(f"{recording_path}: no ground-truth head yaw ({channels.GT_HEAD}) or skeletons "
                             f"({channels.GT_SKELETON}) for the modules run to be scored against (tracks alone are not "
                             "enough; `detta annotate` and `detta import-gt` add them)")
    from detta_studio.filters import FilterConfig
    from detta_studio.pipeline import ScheduleConfig

    stride_one = replace(config, schedule=ScheduleConfig(), filter=FilterConfig())  # raw observations depend on neither
    path = cache_path(recording_path, observation_cache_key(stride_one), directory)
    stats = None
    if not path.is_file():
        with Recording(recording_path) as recording, McapResultsSink(path, recording, stride_one.to_json()) as sink:
            stats = run_pipeline(recording, stride_one, [sink], progress=progress, stages=stages).to_json(stride_one, str(recording_path))
    return results_observations(path), path, stats


def source_observations(source: str, config, progress: bool = True, stages=None) -> tuple[ObservationSet, Path | None]:
    """The observation set of an evaluation source: ``synthetic`` (the bundled synthetic scene, rendered on first
    use), a recording with ground truth, or a stride-1 results MCAP; the modules are those of ``config``
    (a :class:`~detta_studio.pipeline.PipelineConfig`). Returns (observations, the recording the modules ran on,
    or None when ``source`` was a results MCAP). Penn Action is :func:`~detta_studio.evaluate.freeflight.penn_action_observations`."""
    from detta_studio.recording.reader import Recording

    path = source_recording(source, progress)
    with Recording(path) as recording:
        results = has_raw_observations(recording)
    observations, _, _ = recording_observations(path, config, progress, stages)
    return observations, None if results else path


def source_recording(source: str, progress: bool = True) -> Path:
    """``synthetic`` → the sample synthetic recording (rendered if missing); anything else → that file."""
    if source == "synthetic":
        from detta_studio.synthetic.sample import sample_recording

        return sample_recording(progress=progress)
    path = Path(source)
    if not path.is_file():
        raise DettaError(f"{source}: no such recording (sources: penn, synthetic, or an MCAP file)")
    return path
