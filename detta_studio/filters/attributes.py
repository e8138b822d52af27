"""Temporal filtering of the person attributes: head orientation and the 8-joint skeleton, per track.

:class:`HeadFilter` and :class:`SkeletonFilter` turn the analysis modules' observations (records of
:mod:`detta_studio.types`, for the subset of tracks analysed in a frame) into filtered estimates for every live
track, with ``predicted`` set where no observation arrived (free-flight). The filter family is chosen by name
from :data:`FILTERS`; its parameters come from :class:`FilterConfig` (the paper's values by default).

How each attribute is filtered:

* skeleton: 16 linear columns (x, y of the 8 joints, image pixels), parameters per joint group;
* head yaw (radians): one circular column (residuals wrapped to (-pi, pi]), or, for ``gh``, the biternion
  (cos, sin) as two linear columns, read back with atan2 — what the original DetTA code did.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, fields

import numpy as np

from detta_studio.filters.bank import BankOutput, FilterBank
from detta_studio.filters.base import TemporalFilter
from detta_studio.filters.gh import GHFilter
from detta_studio.filters.kalman import KalmanCVFilter
from detta_studio.filters.one_euro import OneEuroFilter
from detta_studio.filters.slots import TrackSlots
from detta_studio.registry import Registry
from detta_studio.types import JOINT_NAMES, HeadOrientation, Skeleton

WRISTS = (JOINT_NAMES.index("left_wrist"), JOINT_NAMES.index("right_wrist"))


def _positions(ids: np.ndarray, wanted: np.ndarray) -> np.ndarray:
    """Index in ``ids`` of each of ``wanted``; an id not in ``ids`` gets some index (its observation is not used:
    the bank ignores observations of tracks that are not live)."""
    ids = np.asarray(ids, dtype=np.int64)
    if len(ids) == 0:
        return np.zeros(len(wanted), np.int64)
    order = np.argsort(ids, kind="stable")
    return order[np.minimum(np.searchsorted(ids[order], wanted), len(ids) - 1)]


def _joint_columns(body: float, wrist: float) -> np.ndarray:
    """(16,) per-column parameter for the x, y columns of the 8 joints: ``wrist`` for wrists, else ``body``."""
    per_joint = np.full(len(JOINT_NAMES), body, dtype=np.float64)
    per_joint[list(WRISTS)] = wrist
    return np.repeat(per_joint, 2)


def _gh(config: FilterConfig, attribute: str, columns: int, angular: bool) -> TemporalFilter:
    if attribute == "head":
        return GHFilter(columns, config.gh.head_g, config.gh.head_h, angular)
    gains = config.gh
    return GHFilter(columns, _joint_columns(gains.body_g, gains.wrist_g), _joint_columns(gains.body_h, gains.wrist_h))


def _keep(config: FilterConfig, attribute: str, columns: int, angular: bool) -> TemporalFilter:
    return GHFilter(columns, 1.0, 0.0, angular)


def _kalman(config: FilterConfig, attribute: str, columns: int, angular: bool) -> TemporalFilter:
    if attribute == "head":
        q, r = config.kalman.head_q, config.kalman.head_r
    else:
        q, r = config.kalman.joint_q, config.kalman.joint_r
    return KalmanCVFilter(columns, q, r, initial_velocity_var=q, angular=angular)


def _one_euro(config: FilterConfig, attribute: str, columns: int, angular: bool) -> TemporalFilter:
    if attribute == "head":
        cutoff, beta = config.one_euro.head_min_cutoff, config.one_euro.head_beta
    else:
        cutoff, beta = config.one_euro.joint_min_cutoff, config.one_euro.joint_beta
    return OneEuroFilter(columns, cutoff, beta, angular=angular)


@dataclass(frozen=True)
class FilterKind:
    """A filter family: ``build(config, attribute, columns, angular)`` builds the batch for ``attribute``
    ("head" or "skeleton"); ``head_as_biternion``: filter head yaw as the (cos, sin) vector instead of the angle.
    Called with a :class:`FilterConfig`, it gives the :class:`ConfiguredFilter` (the registry's factory)."""

    build: Callable[[FilterConfig, str, int, bool], TemporalFilter]
    head_as_biternion: bool
    description: str

    def __call__(self, config: FilterConfig) -> ConfiguredFilter:
        return ConfiguredFilter(self, config)


@dataclass(frozen=True)
class ConfiguredFilter:
    """A filter family with its parameters: :meth:`head` and :meth:`skeleton` build each attribute's batch."""

    kind: FilterKind
    config: FilterConfig

    def head(self) -> TemporalFilter:
        """Head yaw: two linear columns (cos, sin) with ``head_as_biternion``, else one circular column (rad)."""
        biternion = self.kind.head_as_biternion
        return self.kind.build(self.config, "head", 2 if biternion else 1, not biternion)

    def skeleton(self) -> TemporalFilter:
        """The x, y image columns (px) of the 8 joints."""
        return self.kind.build(self.config, "skeleton", 2 * len(JOINT_NAMES), False)


FILTERS: Registry[ConfiguredFilter] = Registry("filter", lambda: FilterConfig(), {
    "gh": FilterKind(_gh, True, "the paper's g-h filter; head yaw filtered as the biternion (cos, sin) vector"),
    "circular-gh": FilterKind(_gh, False, "the paper's g-h filter; head yaw filtered on the circle (wrapped residual)"),
    "kalman": FilterKind(_kalman, False, "constant-velocity Kalman filter; head yaw on the circle"),
    "one-euro": FilterKind(_one_euro, False, "One Euro low-pass (no motion model: holds between observations)"),
    "keep": FilterKind(_keep, False, "hold the last observation (g = 1, h = 0)"),
})
"""Filter family name → factory(:class:`FilterConfig`); what ``--filter`` chooses from.

``gh`` (the default) and ``circular-gh`` differ only for head yaw. The biternion form is the default, chosen on the
shipped BiternionNet's observations of the synthetic scene of the tuning seed (5) and confirmed on the evaluation
seed (0); ``detta eval freeflight --source synthetic`` reports the comparison as ``biternion_vs_circular`` (the
figures: BENCHMARKS.md, "Figures that were in docstrings")."""


@dataclass(frozen=True)
class GHGains:
    """The g-h filter's gains (dimensionless; the paper's values): ``head_g``/``head_h`` for head yaw;
    ``body_g``/``body_h`` for the head, neck, shoulder and elbow joints; ``wrist_g``/``wrist_h`` for the wrists."""

    head_g: float = field(default=0.5, metadata={"help": "g-h gain g for head yaw"})
    head_h: float = field(default=0.02, metadata={"help": "g-h gain h for head yaw"})
    body_g: float = field(default=0.9, metadata={"help": "g for the head, neck, shoulder and elbow joints"})
    body_h: float = field(default=0.2, metadata={"help": "h for the head, neck, shoulder and elbow joints"})
    wrist_g: float = field(default=0.5, metadata={"help": "g for the wrists"})
    wrist_h: float = field(default=0.02, metadata={"help": "h for the wrists"})


@dataclass(frozen=True)
class KalmanNoise:
    """The constant-velocity Kalman filter's noise: acceleration noise density ``*_q`` (rad²/s³ or px²/s³) and
    observation variance ``*_r`` (rad² or px²), for head yaw and for the joints."""

    head_q: float = field(default=1.0, metadata={"flag": "--head-kalman-q", "help": "Kalman acceleration noise for head yaw, rad²/s³"})
    head_r: float = field(default=0.0316, metadata={"flag": "--head-kalman-r", "help": "Kalman observation variance for head yaw, rad²"})
    joint_q: float = field(default=1.0e3, metadata={"flag": "--joint-kalman-q", "help": "Kalman acceleration noise for joints, px²/s³"})
    joint_r: float = field(default=0.1, metadata={"flag": "--joint-kalman-r", "help": "Kalman observation variance for joints, px²"})


@dataclass(frozen=True)
class OneEuroParameters:
    """The One Euro filter's minimum cutoff ``*_min_cutoff`` (Hz) and speed coefficient ``*_beta`` (s/rad or s/px),
    for head yaw and for the joints."""

    head_min_cutoff: float = field(default=3.06, metadata={"flag": "--head-one-euro-min-cutoff", "help": "One Euro minimum cutoff for head yaw, Hz"})
    head_beta: float = field(default=0.316, metadata={"flag": "--head-one-euro-beta", "help": "One Euro speed coefficient for head yaw, s/rad"})
    joint_min_cutoff: float = field(default=30.0, metadata={"flag": "--joint-one-euro-min-cutoff", "help": "One Euro minimum cutoff for joints, Hz"})
    joint_beta: float = field(default=1.0, metadata={"flag": "--joint-one-euro-beta", "help": "One Euro speed coefficient for joints, s/px"})


FAMILY_PARAMETERS = {"gh": GHGains, "kalman": KalmanNoise, "one_euro": OneEuroParameters}
"""The :class:`FilterConfig` field of each family's parameters → its dataclass."""


@dataclass(frozen=True)
class FilterConfig:
    """Which temporal filter runs on every track's attributes, and its parameters.

    ``kind``: a name of :data:`FILTERS`. Each family's parameters: ``gh`` (:class:`GHGains`, also what ``keep``
    is a special case of), ``kalman`` (:class:`KalmanNoise`), ``one_euro`` (:class:`OneEuroParameters`). For every
    family: ``head_confidence_weighted`` / ``joint_confidence_weighted``: scale each update's gain by the
    observation's confidence (for heads the weight is kappa / (kappa + ``kappa_half``); joint confidences are in
    [0, 1] already). Off by default, as in the paper (what weighting changes on the synthetic scene: BENCHMARKS.md,
    ``detta eval freeflight --source synthetic``, ``filtered_vs_raw``). ``max_prediction_s``: an attribute not
    observed for longer is reported as unknown instead of predicted further. ``joint_frame``: ``image`` filters
    joint positions in the image (the paper); ``box`` filters their offsets from the track's box centre, so that
    between observations the joints move with the tracked box.

    The g-h gains are the paper's. The joints' Kalman and One Euro parameters were chosen on Penn Action's train
    split with the mediapipe-fitted noise model, maximising the wrist and elbow PCKh averaged over strides 1, 2, 3,
    5 (``detta sweep kalman|one-euro --attribute elbow|wrist --stride S --json F``): both come out near
    pass-through — on those trajectories smoothing costs more in lag than it removes in noise. The head's were
    chosen the same way on BiternionNet's observations of the synthetic scene of seed 5 (held out from its training
    and from the seed-0 evaluation), maximising PCO averaged over the strides (``detta sweep kalman|one-euro
    --attribute head --source recordings/synthetic-seed5.mcap --stride S``; the Kalman filter depends on q / r only).

    The command-line flags stay flat (``--head-g``, ``--head-kalman-q``, …: :mod:`detta_studio.config_cli`
    flattens the nested parameters), and :meth:`from_json` reads both this form and the flat one of older files.
    """

    kind: str = field(default="gh", metadata={"flag": "--filter", "help": "temporal filter",
                                                       "choices": tuple(FILTERS)})
    gh: GHGains = field(default_factory=GHGains, metadata={"flag_prefix": ""})
    kalman: KalmanNoise = field(default_factory=KalmanNoise)
    one_euro: OneEuroParameters = field(default_factory=OneEuroParameters)
    head_confidence_weighted: bool = field(default=False, metadata={"help": "scale each head update by its kappa"})
    joint_confidence_weighted: bool = field(default=False, metadata={"help": "scale each joint update by its confidence"})
    kappa_half: float = field(default=3.0, metadata={"help": "head kappa that gets weight 0.5 in confidence-weighted updates"})
    max_prediction_s: float = field(default=1.0, metadata={"help": "longest prediction without an observation, s"})
    joint_frame: str = field(default="image", metadata={"help": "filter joints in image pixels (the paper) or as offsets "
                                                                 "from the track's box centre", "choices": ("image", "box")})

    def __post_init__(self) -> None:
        if self.kind not in FILTERS:
            raise ValueError(f"filter kind {self.kind!r}: choose one of {', '.join(FILTERS)}")
        if self.joint_frame not in ("image", "box"):
            raise ValueError(f"joint_frame {self.joint_frame!r}: choose image or box")

    @classmethod
    def from_json(cls, values: dict) -> FilterConfig:
        """From :func:`dataclasses.asdict` of a FilterConfig, or the flat form of older results files (``head_g``,
        ``head_kalman_q``, ``joint_one_euro_beta``, … beside ``kind``); unknown keys are ignored. ValueError /
        TypeError for bad values."""
        top = {f.name for f in fields(cls)} - set(FAMILY_PARAMETERS)
        given = {key: value for key, value in values.items() if key in top}
        for name, parameters in FAMILY_PARAMETERS.items():
            nested = values.get(name) if isinstance(values.get(name), dict) else {}
            flat = {f.name: values[_flat_name(name, f.name)] for f in fields(parameters) if _flat_name(name, f.name) in values}
            given[name] = parameters(**(flat | {k: v for k, v in nested.items() if k in {f.name for f in fields(parameters)}}))
        return cls(**given)


def _flat_name(family: str, parameter: str) -> str:
    """The flat (pre-split) field name of a family parameter: ``gh.head_g`` → ``head_g``, ``kalman.head_q`` →
    ``head_kalman_q``, ``one_euro.joint_beta`` → ``joint_one_euro_beta``."""
    if family == "gh":
        return parameter
    attribute, rest = parameter.split("_", 1)
    return f"{attribute}_{family}_{rest}"


class HeadFilter:
    """Filtered head yaw for every live track (radians, the project's convention). ``track_motion``: keep the
    observed turning rate for :meth:`motion_rate` (the adaptive scheduler). ``slots``: a slot table shared with
    the other per-track state of the pipeline (default: its own)."""

    def __init__(self, config: FilterConfig, track_motion: bool = False, slots: TrackSlots | None = None) -> None:
        self.config = config
        family = FILTERS.make(config.kind, config)
        self.biternion = family.kind.head_as_biternion
        self.bank = FilterBank(family.head(), config.max_prediction_s, track_motion, extra_columns={"kappa": 1}, slots=slots)
        self.uses_weights = config.head_confidence_weighted and config.kind != "keep"

    record = HeadOrientation
    """The record type of observations and estimates."""

    def step(self, track_ids: np.ndarray, timestamp_ns: int, observation: HeadOrientation | None,
             boxes: np.ndarray | None = None) -> HeadOrientation:
        """Advances every track in ``track_ids`` (N,) to ``timestamp_ns`` and folds in ``observation`` (the
        analysed subset, or None). Returns estimates for the tracks that have one (in no particular order),
        ``predicted`` where no observation arrived in this frame; ``confidence`` is the last observation's.
        ``boxes`` (the tracks' boxes) are not needed for head yaw (the signature is every attribute filter's)."""
        if observation is None or not len(observation):
            return self._estimates(self.bank.step(track_ids, timestamp_ns))
        yaw = observation.yaw_rad
        z = np.stack([np.cos(yaw), np.sin(yaw)], axis=1) if self.biternion else yaw[:, None]
        kappa = observation.confidence[:, None]
        weight = np.broadcast_to(kappa / (kappa + self.config.kappa_half), z.shape) if self.uses_weights else None
        out = self.bank.step(track_ids, timestamp_ns, observation.track_ids, z, None, weight)
        slots = out.observed_slots
        live = slots >= 0
        self.bank.extras["kappa"][slots[live]] = kappa[live]
        return self._estimates(out)

    def _estimates(self, out: BankOutput) -> HeadOrientation:
        kappa = self.bank.extras["kappa"][:, 0]
        values, ids, updated = out.values, out.ids, out.updated
        if not out.all_valid:
            keep = out.valid.all(axis=1) & (ids >= 0)
            values, ids, updated, kappa = values[keep], ids[keep], updated[keep], kappa[keep]
        yaw = np.arctan2(values[:, 1], values[:, 0]) if self.biternion else values[:, 0]
        return HeadOrientation(ids, yaw, kappa, ~updated)

    def motion_rate(self, track_ids: np.ndarray, boxes: np.ndarray | None = None) -> np.ndarray:
        """(N,) observed rate of change of each track's head yaw, rad/s (0 for tracks without two observations);
        ``boxes`` are not used (the signature is every attribute filter's)."""
        rate = self.bank.rate_of(track_ids)
        return np.linalg.norm(rate, axis=1) if self.biternion else rate[:, 0]


class SkeletonFilter:
    """Filtered 8-joint skeletons (image pixels) for every live track; ``track_motion`` and ``slots`` as for
    :class:`HeadFilter`. With ``config.joint_frame == "box"`` the filter runs on each joint's offset from its
    track's box centre (px), and estimates are placed at the track's current box: in free-flight the tracker, which
    sees every frame, carries the skeleton along with the person."""

    def __init__(self, config: FilterConfig, track_motion: bool = False, slots: TrackSlots | None = None) -> None:
        self.config = config
        self.relative = config.joint_frame == "box"
        extras = {"confidence": len(JOINT_NAMES), "centre": 2}
        self.bank = FilterBank(FILTERS.make(config.kind, config).skeleton(), config.max_prediction_s, track_motion,
                               extra_columns=extras, slots=slots)
        self.uses_weights = config.joint_confidence_weighted and config.kind != "keep"

    record = Skeleton
    """The record type of observations and estimates."""

    def step(self, track_ids: np.ndarray, timestamp_ns: int, observation: Skeleton | None, boxes: np.ndarray | None = None) -> Skeleton:
        """As :meth:`HeadFilter.step`, for skeletons; joints the module marks not visible are not folded in, and
        keep the confidence of their last observation. ``boxes``: (N, 4) ``x, y, w, h`` px of ``track_ids``,
        needed when filtering relative to the box."""
        centres = None
        if self.relative:
            if boxes is None:
                raise ValueError("joint_frame 'box' needs the tracks' boxes")
            boxes = np.asarray(boxes, dtype=np.float64)
            centres = boxes[:, :2] + boxes[:, 2:] / 2
        if observation is None or not len(observation) or not len(track_ids):
            out = self.bank.step(track_ids, timestamp_ns)
        else:
            joints = observation.joints_px
            if centres is not None:
                joints = joints - centres[_positions(track_ids, observation.track_ids)][:, None, :]
            z = joints.reshape(len(observation), -1)
            observed = np.repeat(observation.visible, 2, axis=1)
            weight = np.repeat(observation.confidence, 2, axis=1) if self.uses_weights else None
            out = self.bank.step(track_ids, timestamp_ns, observation.track_ids, z, observed, weight)
            self._keep_confidence(out.observed_slots, observation)
        if centres is not None:
            self.bank.extras["centre"][self.bank.slots.slots] = centres
        return self._estimates(out)

    def _keep_confidence(self, slots: np.ndarray, observation: Skeleton) -> None:
        confidence = self.bank.extras["confidence"]
        live = slots >= 0
        if live.all():
            confidence[slots] = np.where(observation.visible, observation.confidence, confidence[slots])
        else:
            confidence[slots[live]] = np.where(observation.visible[live], observation.confidence[live], confidence[slots[live]])

    def _estimates(self, out: BankOutput) -> Skeleton:
        n_joints = len(JOINT_NAMES)
        confidence = self.bank.extras["confidence"]
        values = out.values
        if self.relative:
            values = values + np.tile(self.bank.extras["centre"], n_joints)
        if out.all_valid:
            visible = np.ones((len(out.ids), n_joints), bool)
            return Skeleton(out.ids, values.reshape(-1, n_joints, 2), confidence, visible, ~out.updated)
        visible = out.valid[:, 0::2] & out.valid[:, 1::2]
        keep = visible.any(axis=1) & (out.ids >= 0)
        visible, joints = visible[keep], values[keep]
        if not visible.all():
            joints = np.where(np.repeat(visible, 2, axis=1), joints, np.nan)
        return Skeleton(out.ids[keep], joints.reshape(-1, n_joints, 2), confidence[keep], visible, ~out.updated[keep])

    def motion_rate(self, track_ids: np.ndarray, boxes: np.ndarray | None = None) -> np.ndarray:
        """(N,) mean observed speed of each track's joints (0 without two observations): px/s, or with ``boxes``
        (N, 4) ``x, y, w, h`` px in box heights/s (heights below 1 px, or unknown, count as 1 px)."""
        rate = self.bank.rate_of(track_ids)
        speed = np.hypot(rate[:, 0::2], rate[:, 1::2]).mean(axis=1)
        if boxes is None:
            return speed
        heights = np.asarray(boxes, dtype=np.float64)[:, 3]
        return speed / np.maximum(np.nan_to_num(heights, nan=1.0), 1.0)
