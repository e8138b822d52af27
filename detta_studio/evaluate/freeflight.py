"""Free-flight and filtering studies, replayed from cached observations.

An :class:`ObservationSet` holds, for P tracks over F frames, the ground truth and the raw analysis-module
observations of every frame (what a module returns when it runs at stride 1). :func:`replay` then runs the
free-flight scheduler and a filter over it exactly as the pipeline does — at stride s only the scheduled
observations reach the filter, the other frames are predictions — and scores every frame against the truth.
Modules are stateless per call, so an observation a module would make in a frame is the cached one; the speed
side (the analysis stage's Hz) is measured by running the pipeline, not here.

Sources of observation sets: :func:`penn_action_observations` (real joint trajectories of Penn Action, with the
stated :class:`JointNoise` model as the raw module) and :mod:`detta_studio.evaluate.observations` (a results MCAP
of ``detta run`` at stride 1: the real modules' outputs, matched to ground truth).

Tables (percent): :func:`freeflight_table` — the paper's Tables III and IV for strides 1, 2, 3, 5, ``keep``
(hold the last observation, g = 1, h = 0) against ``predict`` (the g-h filter with the paper's gains);
:func:`filtered_vs_raw` — the paper's Fig. 3b / 4b, raw observations against each filter at stride 1.
"""

from __future__ import annotations

import glob
import os
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from detta_studio.errors import DettaError
from detta_studio.evaluate.quality import format_number
from detta_studio.metrics import OrientationAccumulator, SkeletonAccumulator
from detta_studio.filters import FILTERS, AnalysisStep, FilterConfig, ScheduleConfig
from detta_studio.filters.slots import TrackSlots
from detta_studio.types import JOINT_GROUPS, JOINT_NAMES, HeadOrientation, Skeleton

STRIDES = (1, 2, 3, 5)
PENN_FPS = 30.0
"""Penn Action's frame rate (its clips come from 30 fps video; the label files do not store it)."""

PENN_TO_JOINTS = {"head": 0, "left_shoulder": 1, "right_shoulder": 2, "left_elbow": 3, "right_elbow": 4,
                  "left_wrist": 5, "right_wrist": 6}
"""Penn Action joint index of each of our joints; the neck is the midpoint of the shoulders."""


@dataclass
class ObservationSet:
    """Ground truth and raw observations of P tracks over F frames (rows = frames, columns = tracks).

    ``timestamps_s``: (F,). ``alive``: (F, P) bool, the track exists in the frame. Skeleton (or None):
    ``truth_joints`` (F, P, 8, 2) px, ``truth_visible`` (F, P, 8), ``head_size_px`` (F, P) px,
    ``raw_joints`` (F, P, 8, 2) px, ``raw_visible`` (F, P, 8) (False = the module gave no joint),
    ``raw_confidence`` (F, P, 8). Head (or None): ``truth_yaw`` (F, P) rad (NaN = no truth),
    ``raw_yaw`` (F, P) rad (NaN = no observation), ``raw_kappa`` (F, P). ``boxes_px`` (F, P, 4) ``x, y, w, h`` or None:
    the person's (track's) box, which box-relative joint filtering and the adaptive scheduler use. ``description``: where it came from.
    """

    timestamps_s: np.ndarray
    alive: np.ndarray
    description: dict
    truth_joints: np.ndarray | None = None
    truth_visible: np.ndarray | None = None
    head_size_px: np.ndarray | None = None
    raw_joints: np.ndarray | None = None
    raw_visible: np.ndarray | None = None
    raw_confidence: np.ndarray | None = None
    truth_yaw: np.ndarray | None = None
    raw_yaw: np.ndarray | None = None
    raw_kappa: np.ndarray | None = None
    boxes_px: np.ndarray | None = None

    @property
    def has_skeleton(self) -> bool:
        return self.truth_joints is not None

    @property
    def has_head(self) -> bool:
        return self.truth_yaw is not None

    @property
    def frames(self) -> int:
        return len(self.timestamps_s)

    @property
    def tracks(self) -> int:
        return self.alive.shape[1]


# -- Penn Action ----------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class JointNoise:
    """The stand-in "raw skeleton module" for a source without one: per joint and frame, in head sizes (the PCKh
    unit, so the model is scale-free), with time constants in seconds (so it holds at any frame rate).

    observation = truth + white Gaussian (sd ``white_sd`` per axis) + a temporally correlated Gaussian (AR(1),
    stationary sd ``correlated_sd``, correlation time ``correlation_time_s``) + during an *outlier episode* a
    displacement drawn when the episode starts (direction uniform, length uniform in [``outlier_radius_min``,
    ``outlier_radius_max``] head sizes) and held until it ends: a module that latches onto the wrong body part
    stays wrong for a while. Episodes cover ``outlier_rate`` of the frames and last ``outlier_duration_s`` on
    average (a two-state Markov chain per joint). With probability ``dropout_rate`` the module returns no joint
    (``dropout_rate_invisible`` where the truth is occluded). Confidence is 1 everywhere (the model has no honest
    confidence to give).

    The defaults are :func:`fit_joint_noise` of the mediapipe skeleton module on the synthetic scene (seed 0,
    renderer version 2, 300 frames at 15 fps, ground-truth boxes): ``detta eval freeflight --source synthetic
    --head none`` reports the fit as ``fitted_noise``.
    """

    white_sd: float = field(default=0.08, metadata={"help": "white Gaussian sd per axis, head sizes"})
    correlated_sd: float = field(default=0.11, metadata={"help": "temporally correlated Gaussian sd per axis, head sizes"})
    correlation_time_s: float = field(default=0.197, metadata={"help": "correlation time of the correlated part, s"})
    outlier_rate: float = field(default=0.05, metadata={"help": "share of joint-frames in an outlier episode"})
    outlier_duration_s: float = field(default=0.184, metadata={"help": "mean length of an outlier episode, s"})
    outlier_radius_min: float = field(default=1.0, metadata={"help": "shortest outlier displacement, head sizes"})
    outlier_radius_max: float = field(default=2.234, metadata={"help": "longest outlier displacement, head sizes"})
    dropout_rate: float = field(default=0.079, metadata={"help": "share of visible joints the module misses"})
    dropout_rate_invisible: float = field(default=0.589, metadata={"help": "share of occluded joints the module misses"})
    seed: int = field(default=0, metadata={"help": "random seed of the noise"})

    def observe(self, truth: np.ndarray, visible: np.ndarray, head_size: np.ndarray, alive: np.ndarray,
                frame_interval_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(F, P, J, 2) truth px, (F, P, J) visible, (F, P) head size px, (F, P) alive, seconds between frames →
        (observed joints px, observed (bool)), both for every frame."""
        rng = np.random.default_rng(self.seed)
        frames, cells = truth.shape[0], truth.shape[1:-1]
        rho = float(np.exp(-frame_interval_s / self.correlation_time_s)) if self.correlation_time_s > 0 else 0.0
        episode_frames = max(self.outlier_duration_s / frame_interval_s, 1.0)
        stay = 1.0 - 1.0 / episode_frames
        rate = min(max(self.outlier_rate, 0.0), 0.999)
        enter = min(rate / (1.0 - rate) * (1.0 - stay), 1.0)
        error = np.empty(truth.shape)
        correlated = rng.normal(0.0, self.correlated_sd, (*cells, 2))
        in_episode = rng.random(cells) < rate
        displacement = self._displacements(rng, cells)
        for frame in range(frames):
            if frame:
                correlated = rho * correlated + rng.normal(0.0, self.correlated_sd * np.sqrt(1 - rho**2), correlated.shape)
                starting = ~in_episode & (rng.random(cells) < enter)
                in_episode = np.where(in_episode, rng.random(cells) < stay, starting)
                displacement = np.where(starting[..., None], self._displacements(rng, cells), displacement)
            error[frame] = correlated + rng.normal(0.0, self.white_sd, correlated.shape) + np.where(in_episode[..., None], displacement, 0.0)
        observed = truth + error * head_size[..., None, None]
        dropout = np.where(visible, self.dropout_rate, self.dropout_rate_invisible)
        present = (rng.random(visible.shape) >= dropout) & alive[..., None] & np.isfinite(truth).all(axis=-1)
        return observed, present

    def _displacements(self, rng: np.random.Generator, cells: tuple[int, ...]) -> np.ndarray:
        """(*cells, 2) outlier displacements, head sizes."""
        angle = rng.uniform(0.0, 2 * np.pi, cells)
        radius = rng.uniform(self.outlier_radius_min, self.outlier_radius_max, cells)
        return np.stack([np.cos(angle), np.sin(angle)], axis=-1) * radius[..., None]


def fit_joint_noise(observations: ObservationSet, outlier_threshold: float = 1.0) -> JointNoise:
    """The :class:`JointNoise` whose statistics match a real module's errors in ``observations`` (raw joints
    against the truth, in head sizes): errors beyond ``outlier_threshold`` head sizes are outliers (their share,
    the persistence of consecutive outlier frames, the median length: radius range [threshold, 2·median −
    threshold]); the rest give the white and correlated parts (variance and the lag-1 and lag-2
    autocovariances); dropouts are the share of truth joints without an observation."""
    if not observations.has_skeleton:
        raise DettaError("fitting the joint noise needs skeleton observations")
    alive = observations.alive[..., None]
    scored = observations.truth_visible & alive & np.isfinite(observations.head_size_px)[..., None]
    detected = observations.raw_visible
    error = (observations.raw_joints - observations.truth_joints) / observations.head_size_px[..., None, None]
    measured = scored & detected
    magnitude = np.linalg.norm(error, axis=-1)
    outlier = measured & (magnitude > outlier_threshold)
    if not measured.any():
        raise DettaError("no observed joints with ground truth to fit the noise to")
    interval = float(np.median(np.diff(observations.timestamps_s))) if observations.frames > 1 else 1.0
    both = measured[1:] & measured[:-1]
    previous = both & outlier[:-1]
    stay = float((outlier[1:] & previous).sum() / max(previous.sum(), 1))
    duration = interval / max(1.0 - stay, 1e-3)
    median_radius = float(np.median(magnitude[outlier])) if outlier.any() else outlier_threshold
    inlier = np.where((measured & ~outlier)[..., None], error, np.nan)
    mean = np.nanmean(inlier)
    variance = float(np.nanvar(inlier))

    def autocovariance(lag: int) -> float:
        a, b = inlier[lag:] - mean, inlier[:-lag] - mean
        ok = np.isfinite(a) & np.isfinite(b)
        return float(np.mean(a[ok] * b[ok])) if ok.any() else 0.0

    lag1, lag2 = autocovariance(1), autocovariance(2)
    rho = float(np.clip(lag2 / lag1, 0.01, 0.99)) if lag1 > 0 else 0.01
    correlated_variance = min(lag1 / rho, variance) if lag1 > 0 else 0.0
    return JointNoise(
        white_sd=round(float(np.sqrt(variance - correlated_variance)), 3),
        correlated_sd=round(float(np.sqrt(correlated_variance)), 3),
        correlation_time_s=round(float(-interval / np.log(rho)), 3),
        outlier_rate=round(float(outlier.sum() / measured.sum()), 3),
        outlier_duration_s=round(duration, 3),
        outlier_radius_min=outlier_threshold,
        outlier_radius_max=round(max(2 * median_radius - outlier_threshold, outlier_threshold), 3),
        dropout_rate=round(float(1 - detected[scored].mean()), 3),
        dropout_rate_invisible=round(float(1 - detected[~observations.truth_visible & alive].mean()), 3)
        if (~observations.truth_visible & alive).any() else 0.0,
    )


def _penn_clip(path: str) -> dict:
    from scipy.io import loadmat

    try:
        label = loadmat(path)
        x, y = np.asarray(label["x"], np.float64), np.asarray(label["y"], np.float64)
        visibility = np.asarray(label["visibility"]).astype(bool)
        split = int(np.asarray(label["train"]).ravel()[0])
        bbox = np.asarray(label["bbox"], np.float64)
    except (KeyError, ValueError, OSError) as error:
        raise DettaError(f"{path}: not a Penn Action label file ({error})") from None
    if x.ndim != 2 or x.shape[1] != 13 or x.shape != y.shape or visibility.shape != x.shape:
        raise DettaError(f"{path}: x, y, visibility: expected (frames, 13), got {x.shape}, {y.shape}, {visibility.shape}")
    frames = x.shape[0]
    joints = np.full((frames, len(JOINT_NAMES), 2), np.nan)
    visible = np.zeros((frames, len(JOINT_NAMES)), bool)
    for name, column in PENN_TO_JOINTS.items():
        index = JOINT_NAMES.index(name)
        joints[:, index] = np.stack([x[:, column], y[:, column]], axis=1)
        visible[:, index] = visibility[:, column]
    neck = JOINT_NAMES.index("neck")
    joints[:, neck] = 0.5 * (joints[:, JOINT_NAMES.index("left_shoulder")] + joints[:, JOINT_NAMES.index("right_shoulder")])
    visible[:, neck] = visibility[:, 1] & visibility[:, 2]
    head_neck = np.linalg.norm(joints[:, 0] - joints[:, neck], axis=1)
    usable = visible[:, 0] & visible[:, neck]
    if usable.any():
        head_size = float(np.median(head_neck[usable]))
    else:
        head_size = float(np.median(bbox[:, 3] - bbox[:, 1])) / 8.0 if len(bbox) else np.nan
    boxes = np.full((frames, 4), np.nan)
    if bbox.shape == (frames, 4):  # Penn's bbox is x1, y1, x2, y2
        boxes = np.concatenate([bbox[:, :2], bbox[:, 2:] - bbox[:, :2]], axis=1)
    return {"joints": joints, "visible": visible, "head_size": head_size, "train": split == 1, "boxes": boxes}


def penn_action_observations(folder: str | os.PathLike, split: str = "test", noise: JointNoise = JointNoise(),
                             limit: int | None = None) -> ObservationSet:
    """Penn Action clips (``folder``/labels/*.mat) as tracks, all starting at frame 0, at :data:`PENN_FPS`.

    ``split``: "train", "test" or "all" (the dataset's own split). 8 joints: Penn's head, shoulders, elbows,
    wrists; neck = shoulder midpoint (visible when both shoulders are). Head size (the PCKh unit) per clip: the
    median head–neck distance over frames where both are visible (bounding-box height / 8 if never). Raw
    observations come from ``noise``. ``limit``: at most this many clips (in file order).
    """
    if split not in ("train", "test", "all"):
        raise DettaError(f"split {split!r}: choose train, test or all")
    paths = sorted(glob.glob(os.path.join(os.fspath(folder), "labels", "*.mat")))
    if not paths:
        raise DettaError(f"{folder}: no Penn Action label files (labels/*.mat)")
    clips = [clip for clip in map(_penn_clip, paths) if split == "all" or clip["train"] == (split == "train")]
    clips = clips[:limit] if limit else clips
    if not clips:
        raise DettaError(f"{folder}: no clips in split {split}")
    frames, tracks, n_joints = max(len(c["joints"]) for c in clips), len(clips), len(JOINT_NAMES)
    alive = np.zeros((frames, tracks), bool)
    truth = np.full((frames, tracks, n_joints, 2), np.nan)
    visible = np.zeros((frames, tracks, n_joints), bool)
    head_size = np.full((frames, tracks), np.nan)
    boxes = np.full((frames, tracks, 4), np.nan)
    for track, clip in enumerate(clips):
        length = len(clip["joints"])
        alive[:length, track] = True
        boxes[:length, track] = clip["boxes"]
        truth[:length, track] = clip["joints"]
        visible[:length, track] = clip["visible"]
        head_size[:length, track] = clip["head_size"]
    raw, present = noise.observe(truth, visible, head_size, alive, 1.0 / PENN_FPS)
    return ObservationSet(
        timestamps_s=np.arange(frames) / PENN_FPS, alive=alive,
        description={"source": "penn", "folder": os.fspath(folder), "split": split, "clips": tracks,
                     "track_frames": int(alive.sum()), "fps": PENN_FPS, "noise": asdict(noise)},
        truth_joints=truth, truth_visible=visible, head_size_px=head_size,
        raw_joints=raw, raw_visible=present, raw_confidence=np.ones(visible.shape), boxes_px=boxes)


# -- replay ---------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ReplayConfig:
    """One replay: ``filter``; ``raw``: score the observations themselves instead (those of the frames a module ran,
    missing elsewhere); ``schedule``: when each module runs, as in the pipeline."""

    filter: FilterConfig = FilterConfig()
    raw: bool = False
    schedule: ScheduleConfig = ScheduleConfig()


def replay(observations: ObservationSet, config: ReplayConfig) -> dict:
    """Runs each attribute's :class:`~detta_studio.filters.AnalysisStep` over the observation set frame by frame,
    scoring every live track in every frame (every live track may be analysed: the set holds no tentative ones).

    Returns ``{"skeleton": SkeletonAccumulator result or None, "head": OrientationAccumulator result or None,
    "analysed_share": {"skeleton": x, "head": y}}`` (share of track-frames the module ran on).
    """
    slots = TrackSlots()
    present = {"skeleton": observations.has_skeleton, "head": observations.has_head}
    steps = {attribute: AnalysisStep.build(attribute, config.filter, config.schedule, slots) for attribute in ("skeleton", "head")}
    skeleton_score, head_score = SkeletonAccumulator(), OrientationAccumulator()
    analysed = {"skeleton": 0, "head": 0}
    n_joints = len(JOINT_NAMES)

    def skeletons(frame: int, due_ids: np.ndarray) -> Skeleton:
        return Skeleton(due_ids, observations.raw_joints[frame, due_ids], observations.raw_confidence[frame, due_ids],
                        observations.raw_visible[frame, due_ids])

    def heads(frame: int, due_ids: np.ndarray) -> HeadOrientation:
        due_ids = due_ids[np.isfinite(observations.raw_yaw[frame, due_ids])]  # the module saw no head there
        return HeadOrientation(due_ids, observations.raw_yaw[frame, due_ids], observations.raw_kappa[frame, due_ids])

    analysers = {"skeleton": skeletons, "head": heads}
    for frame in range(observations.frames):
        ids = np.flatnonzero(observations.alive[frame])
        t_ns = int(round(observations.timestamps_s[frame] * 1e9))
        boxes = None if observations.boxes_px is None else observations.boxes_px[frame, ids]
        estimates = {}
        for attribute, step in steps.items():
            if not present[attribute]:
                continue
            due = step.select(ids, boxes)
            observed = step.observe(due, lambda rows: analysers[attribute](frame, ids[rows]))
            analysed[attribute] += len(observed)
            estimates[attribute] = observed if config.raw else step.fold(ids, boxes, t_ns, observed)
        if "skeleton" in estimates:
            joints, valid = _rows_by_id(estimates["skeleton"], len(observations.alive[frame]), n_joints)
            skeleton_score.add(joints[ids], valid[ids], observations.truth_joints[frame, ids],
                               observations.truth_visible[frame, ids], observations.head_size_px[frame, ids])
        if "head" in estimates:
            yaw = np.full(observations.tracks, np.nan)
            yaw[estimates["head"].track_ids] = estimates["head"].yaw_rad
            scored = ids[np.isfinite(observations.truth_yaw[frame, ids])]
            head_score.add(yaw[scored], observations.truth_yaw[frame, scored])
    track_frames = max(int(observations.alive.sum()), 1)
    return {
        "skeleton": skeleton_score.result() if observations.has_skeleton else None,
        "head": head_score.result() if observations.has_head else None,
        "analysed_share": {name: count / track_frames for name, count in analysed.items()},
    }


def _rows_by_id(skeleton: Skeleton, tracks: int, n_joints: int) -> tuple[np.ndarray, np.ndarray]:
    """Scatters a Skeleton record into (tracks, 8, 2) joints and (tracks, 8) valid arrays indexed by track id."""
    joints = np.full((tracks, n_joints, 2), np.nan)
    valid = np.zeros((tracks, n_joints), bool)
    joints[skeleton.track_ids] = skeleton.joints_px
    valid[skeleton.track_ids] = skeleton.visible
    return joints, valid


# -- tables ---------------------------------------------------------------------------------------------------------
def _quality(result: dict) -> dict:
    """The table cells of one replay: PCKh per joint group and PCO (percent), offsets."""
    cells: dict = {}
    if result["skeleton"] is not None:
        cells.update({group: result["skeleton"]["pckh"][group] for group in JOINT_GROUPS})
        cells["pckh_mean"] = result["skeleton"]["pckh"]["mean"]
        cells["offset_px"] = result["skeleton"]["offset_px"]
    if result["head"] is not None:
        cells["pco"] = result["head"]["pco"]
        cells["mae_deg"] = result["head"]["mae_deg"]
    return cells


def freeflight_table(observations: ObservationSet, predict: FilterConfig = FilterConfig(), strides: tuple[int, ...] = STRIDES,
                     stagger: bool = True, adaptive: bool = False) -> dict:
    """``{"1": {"keep": cells, "predict": cells, "analysed_share": {...}}, "2": ...}`` — the paper's Tables III
    (PCKh per joint group) and IV (PCO). ``keep``: hold the last observation; ``predict``: ``predict`` filter."""
    keep = replace(predict, kind="keep")
    table = {}
    for stride in strides:
        row = {}
        for name, filter_config in (("keep", keep), ("predict", predict)):
            result = replay(observations, ReplayConfig(filter=filter_config, schedule=ScheduleConfig.every(stride, stagger=stagger, adaptive=adaptive)))
            row[name] = _quality(result)
            row["analysed_share"] = result["analysed_share"]
        table[str(stride)] = row
    return table


def filtered_vs_raw(observations: ObservationSet, base: FilterConfig = FilterConfig(), kinds: tuple[str, ...] = tuple(FILTERS)) -> dict:
    """The paper's Fig. 3b / 4b at stride 1: ``{"raw": cells, kind: cells, ...}`` for every filter kind, and
    ``base`` with each attribute's confidence weighting switched where the observations carry real confidences."""
    table = {"raw": _quality(replay(observations, ReplayConfig(filter=base, raw=True)))}
    for kind in kinds:
        table[kind] = _quality(replay(observations, ReplayConfig(filter=replace(base, kind=kind))))
    if base.kind != "keep":
        for attribute, present in (("head", observations.has_head), ("joint", observations.has_skeleton)):
            flag = f"{attribute}_confidence_weighted"
            if present and _has_confidences(observations, attribute):
                weighted = replace(base, **{flag: not getattr(base, flag)})
                name = f"{base.kind}, {attribute} {'confidence-weighted' if getattr(weighted, flag) else 'unweighted'}"
                table[name] = _quality(replay(observations, ReplayConfig(filter=weighted)))
    return table


def _has_confidences(observations: ObservationSet, attribute: str) -> bool:
    """Whether the raw observations of ``attribute`` ("head" or "joint") carry confidences other than 1 (a real
    module's, not the noise model's)."""
    if attribute == "head":
        values = observations.raw_kappa[np.isfinite(observations.raw_yaw)]
    else:
        values = observations.raw_confidence[observations.raw_visible]
    return bool(len(values)) and not np.allclose(values, 1.0)


def adaptive_table(observations: ObservationSet, predict: FilterConfig = FilterConfig(), strides: tuple[int, ...] = STRIDES) -> dict:
    """The adaptive scheduler at each nominal stride > 1 against the fixed one: ``{"3": {"fixed": cells,
    "adaptive": cells, "analysed_share": {"fixed": x, "adaptive": y}}, ...}`` — compare quality at the cost each
    actually spent (its share of track-frames analysed)."""
    table = {}
    for stride in strides:
        if stride == 1:
            continue
        row: dict = {"analysed_share": {}}
        for name, adaptive in (("fixed", False), ("adaptive", True)):
            result = replay(observations, ReplayConfig(filter=predict, schedule=ScheduleConfig.every(stride, adaptive=adaptive)))
            row[name] = _quality(result)
            share = result["analysed_share"]
            row["analysed_share"][name] = share["skeleton"] if observations.has_skeleton else share["head"]
        table[str(stride)] = row
    return table


def biternion_vs_circular(observations: ObservationSet, base: FilterConfig = FilterConfig(),
                          strides: tuple[int, ...] = STRIDES) -> dict:
    """Head yaw filtered on the circle (``circular-gh``) against the biternion vector (``gh``, the original
    code's way), same gains, per stride: ``{"1": {"circular-gh": {"pco", "mae_deg"}, "gh": {...}}, ...}``."""
    table = {}
    for stride in strides:
        row = {}
        for kind in ("circular-gh", "gh"):
            head = replay(observations, ReplayConfig(filter=replace(base, kind=kind), schedule=ScheduleConfig.every(stride)))["head"]
            row[kind] = {"pco": head["pco"], "mae_deg": head["mae_deg"]}
        table[str(stride)] = row
    return table


def freeflight_report(observations: ObservationSet, predict: FilterConfig = FilterConfig(), strides: tuple[int, ...] = STRIDES,
                      stagger: bool = True, hz: dict[str, dict] | None = None) -> dict:
    """Everything ``detta eval freeflight`` reports, as JSON-ready dicts (percent, px, degrees).

    ``hz``: stride → {"hz": analysis-stage Hz, ...} measured by running the pipeline, or None where the source has
    no analysis modules to run (Penn Action: only the share of track-frames analysed is given).
    """
    table = freeflight_table(observations, predict, strides, stagger)
    for stride, row in table.items():
        row.update((hz or {}).get(stride, {"hz": None}))
    report: dict = {
        "source": observations.description.get("source"),
        **({"fitted_noise": asdict(fit_joint_noise(observations))} if observations.has_skeleton and "noise" not in observations.description else {}),
        "description": observations.description,
        "config": {"predict": asdict(predict), "keep": "hold the last observation (g = 1, h = 0)",
                   "strides": list(strides), "stagger": stagger},
        "strides": table,
        "filtered_vs_raw": filtered_vs_raw(observations, predict),
        "adaptive": adaptive_table(observations, predict, strides),
    }
    if observations.has_head:
        report["biternion_vs_circular"] = biternion_vs_circular(observations, predict, strides)
    if observations.has_skeleton and observations.boxes_px is not None:
        other = "box" if predict.joint_frame == "image" else "image"
        report["joint_frame"] = {predict.joint_frame: table, other: freeflight_table(observations, replace(predict, joint_frame=other), strides, stagger)}
    return report


def freeflight_markdown(report: dict) -> str:
    """The report as Markdown tables: Table III (PCKh per joint group), Table IV (PCO), filtered vs raw."""
    lines = [f"Source: {report['source']} — {', '.join(f'{k} {v}' for k, v in report['description'].items() if not isinstance(v, dict))}", ""]
    strides = report["strides"]
    first = next(iter(strides.values()))
    hz_header = "analysis Hz" if any(row.get("hz") is not None for row in strides.values()) else "share analysed"

    def performance(row: dict, attribute: str) -> str:
        if row.get("hz") is not None:
            return format_number(row["hz"])
        return format_number(100.0 * row["analysed_share"][attribute]) + " %"

    if "wrists" in first["keep"]:
        lines += ["Free-flight, skeleton (PCKh %, the paper's Table III)", "",
                  "| stride | head/neck keep | predict | shoulders keep | predict | elbows keep | predict | wrists keep | predict "
                  f"| {hz_header} |", "|---" * 10 + "|"]
        for stride, row in strides.items():
            cells = [f"{format_number(row['keep'][g])} | {format_number(row['predict'][g])}" for g in JOINT_GROUPS]
            lines.append(f"| {stride} | " + " | ".join(cells) + f" | {performance(row, 'skeleton')} |")
        lines.append("")
    if "pco" in first["keep"]:
        lines += ["Free-flight, head orientation (PCO %, the paper's Table IV)", "",
                  f"| stride | keep | predict | {hz_header} |", "|---|---|---|---|"]
        for stride, row in strides.items():
            lines.append(f"| {stride} | {format_number(row['keep']['pco'])} | {format_number(row['predict']['pco'])} | {performance(row, 'head')} |")
        lines.append("")
    comparison = report["filtered_vs_raw"]
    sample = comparison["raw"]
    columns = [c for c in ("offset_px", *JOINT_GROUPS, "pckh_mean", "mae_deg", "pco") if c in sample]
    lines += ["Filtered vs raw at stride 1 (the paper's Fig. 3b / 4b; offsets px / degrees, the rest %)", "",
              "| | " + " | ".join(columns) + " |", "|---" * (len(columns) + 1) + "|"]
    for name, cells in comparison.items():
        lines.append(f"| {name} | " + " | ".join(format_number(cells.get(c), 2 if "offset" in c or "mae" in c else 1) for c in columns) + " |")
    if report.get("adaptive"):
        quality = "pckh_mean" if "pckh_mean" in sample else "pco"
        lines += ["", f"Adaptive vs fixed schedule, predict filter ({quality} %, share of track-frames analysed)", "",
                  "| nominal stride | fixed | share | adaptive | share |", "|---|---|---|---|---|"]
        for stride, row in report["adaptive"].items():
            lines.append(f"| {stride} | {format_number(row['fixed'].get(quality))} | {format_number(100 * row['analysed_share']['fixed'])} % | "
                         f"{format_number(row['adaptive'].get(quality))} | {format_number(100 * row['analysed_share']['adaptive'])} % |")
    if "joint_frame" in report:
        frames = report["joint_frame"]
        lines += ["", "Joints filtered in the image (the paper) vs relative to the track's box (mean PCKh %)", "",
                  "| stride | image keep | image predict | box keep | box predict |", "|---|---|---|---|---|"]
        for stride in frames["image"]:
            cells = [format_number(frames[f][stride][column].get("pckh_mean")) for f in ("image", "box") for column in ("keep", "predict")]
            lines.append(f"| {stride} | " + " | ".join(cells) + " |")
    if "biternion_vs_circular" in report:
        lines += ["", "Head yaw: circular g-h against the biternion vector (PCO % / mean error °)", "",
                  "| stride | circular-gh PCO | gh (biternion) PCO | circular-gh error | gh error |", "|---|---|---|---|---|"]
        for stride, row in report["biternion_vs_circular"].items():
            lines.append(f"| {stride} | {format_number(row['circular-gh']['pco'])} | {format_number(row['gh']['pco'])} | "
                         f"{format_number(row['circular-gh']['mae_deg'], 2)} | {format_number(row['gh']['mae_deg'], 2)} |")
    return "\n".join(lines) + "\n"
