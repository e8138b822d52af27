"""The paper's g-h heatmaps (Fig. 3a / 4a): quality of a filter over a grid of its two parameters, against raw.

:data:`SWEEPS` names the grids: ``gh`` (g, h: the paper's figure), ``kalman`` (q, r) and ``one-euro``
(min_cutoff, beta), used to choose those filters' parameters on training data. Every parameter pair runs at once:
the filter gets one column per pair and coordinate, so one frame of the sweep is one vectorised predict/update
over tracks × pairs, and a whole sweep over cached observations
(:class:`~detta_studio.evaluate.freeflight.ObservationSet`) takes seconds.
"""

from __future__ import annotations

import numpy as np

from detta_studio.errors import DettaError
from detta_studio.evaluate.freeflight import ObservationSet
from detta_studio.metrics import angular_error_rad, pckh_hits
from collections.abc import Callable
from dataclasses import dataclass

from detta_studio.filters import FreeFlightScheduler, GHFilter, KalmanCVFilter, OneEuroFilter, TemporalFilter
from detta_studio.types import JOINT_GROUPS

ATTRIBUTES = {"head": None, "head-neck": "head_neck", "shoulder": "shoulders", "elbow": "elbows", "wrist": "wrists"}
"""Sweepable attribute → joint group (None: head orientation)."""

PCO_THRESHOLD_RAD = np.deg2rad(45.0)


@dataclass(frozen=True)
class SweepKind:
    """A filter with two parameters to sweep: ``names``; ``make(columns, first, second, angular)`` builds the batch
    with per-column parameters; default grids for joints (px) and for head yaw (rad)."""

    names: tuple[str, str]
    make: Callable[[int, np.ndarray, np.ndarray, bool], TemporalFilter]
    joint_grid: tuple[tuple[float, ...], tuple[float, ...]]
    head_grid: tuple[tuple[float, ...], tuple[float, ...]]


def _log_grid(low: float, high: float, count: int) -> tuple[float, ...]:
    return tuple(float(f"{v:.3g}") for v in np.logspace(np.log10(low), np.log10(high), count))


GH_GRID = (tuple(np.round(np.linspace(0.0, 1.0, 11), 2)), (0.0, 0.01, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 1.0))
SWEEPS: dict[str, SweepKind] = {
    "gh": SweepKind(("g", "h"), lambda n, g, h, angular: GHFilter(n, g, h, angular), GH_GRID, GH_GRID),
    "kalman": SweepKind(("q", "r"), lambda n, q, r, angular: KalmanCVFilter(n, q, r, q, angular),
                        (_log_grid(1e2, 1e8, 7), _log_grid(0.1, 1e3, 9)), (_log_grid(0.1, 1e4, 6), _log_grid(1e-3, 1.0, 7))),
    "one-euro": SweepKind(("min_cutoff", "beta"), lambda n, c, b, angular: OneEuroFilter(n, c, b, angular=angular),
                          (_log_grid(0.1, 30.0, 6), (0.0,) + _log_grid(1e-4, 1.0, 9)), (_log_grid(0.1, 30.0, 6), (0.0,) + _log_grid(0.01, 10.0, 7))),
}
"""Sweep name → its two parameters and grids; what ``detta sweep NAME`` chooses from."""


def sweep_grid(kind: str, attribute: str, first=None, second=None) -> tuple[list[float], list[float]]:
    """The two parameters' values a sweep runs over: ``first`` and ``second`` where given, else the kind's default
    grid for the attribute (joints in px, head yaw in rad). DettaError for an unknown kind or attribute."""
    if kind not in SWEEPS:
        raise DettaError(f"sweep {kind!r}: choose one of {', '.join(SWEEPS)}")
    if attribute not in ATTRIBUTES:
        raise DettaError(f"attribute {attribute!r}: choose one of {', '.join(ATTRIBUTES)}")
    default_first, default_second = SWEEPS[kind].head_grid if ATTRIBUTES[attribute] is None else SWEEPS[kind].joint_grid
    return list(default_first if first is None else first), list(default_second if second is None else second)


def merge_sweeps(parts: list[dict]) -> dict:
    """One sweep result from the results of :func:`filter_sweep` over consecutive slices of the first parameter's
    values (the same second values, observations and stride): their metric rows stacked in order. Raw scores and
    counts do not depend on the parameters, so the parts agree on them (checked)."""
    merged = {**parts[0], "first": [v for part in parts for v in part["first"]],
              "metrics": {name: [row for part in parts for row in part["metrics"][name]] for name in parts[0]["metrics"]}}
    for part in parts[1:]:
        if (part["raw"], part["count"], part["second"]) != (merged["raw"], merged["count"], merged["second"]):
            raise ValueError("sweep parts of different observations or grids cannot be merged")
    return merged


def filter_sweep(observations: ObservationSet, attribute: str, kind: str = "gh", first=None, second=None, stride: int = 1,
                 max_prediction_s: float = 1.0) -> dict:
    """Scores the filter ``kind`` for every parameter pair of the grid (``first`` × ``second``, default: the
    kind's grid) on one attribute, and the raw observations.

    Joints: PCKh (%) and offset (px) of the attribute's joint group; head: PCO (%) and mean angular error (deg),
    filtered on the circle. At ``stride`` > 1 the module runs every s-th frame (staggered) and the filter predicts
    between; raw then counts the frames without an observation as misses. Returns ``{"attribute", "filter",
    "parameters": [name, name], "first", "second", "metrics": {name: (F, S) list}, "raw": {name: value}, "stride"}``.
    """
    first, second = sweep_grid(kind, attribute, first, second)
    group = ATTRIBUTES[attribute]
    if group is None and not observations.has_head:
        raise DettaError("this source has no head orientation to sweep")
    if group is not None and not observations.has_skeleton:
        raise DettaError("this source has no skeletons to sweep")
    sweep = SWEEPS[kind]
    first_grid, second_grid = np.meshgrid(np.asarray(first, float), np.asarray(second, float), indexing="ij")
    pairs = first_grid.size
    joints = list(JOINT_GROUPS[group]) if group else []
    coordinates = 2 * len(joints) if group else 1
    columns = pairs * coordinates
    tracks = observations.tracks
    batch = sweep.make(columns, np.repeat(first_grid.ravel(), coordinates), np.repeat(second_grid.ravel(), coordinates), group is None)
    batch.add_rows(tracks)
    scheduler = FreeFlightScheduler(stride)
    sums = {"hit": np.zeros(pairs), "count": 0.0, "error": np.zeros(pairs), "measured": np.zeros(pairs),
            "raw_hit": 0.0, "raw_error": 0.0, "raw_measured": 0.0}
    previous_t = observations.timestamps_s[0]
    all_rows = np.arange(tracks)
    for frame in range(observations.frames):
        alive = observations.alive[frame]
        ids = np.flatnonzero(alive)
        due = np.zeros(tracks, bool)
        due[ids[scheduler.select(ids)]] = True
        t = observations.timestamps_s[frame]
        batch.predict(t - previous_t)
        previous_t = t
        if group:
            z = observations.raw_joints[frame][:, joints].reshape(tracks, -1)
            present = observations.raw_visible[frame][:, joints] & due[:, None]
            observed = np.repeat(present, 2, axis=1)
        else:
            z = observations.raw_yaw[frame][:, None]
            present = (np.isfinite(z[:, 0]) & due)[:, None]
            observed = present
        batch.update(all_rows, np.tile(z, pairs), np.tile(observed, pairs))
        valid = batch.initialised & (batch.since_update_s <= max_prediction_s)
        estimate = np.where(valid, batch.estimate(), np.nan)[ids]
        if group:
            _score_joints(sums, observations, frame, ids, joints, estimate, present[ids], pairs)
        else:
            _score_head(sums, observations, frame, ids, estimate, present[ids, 0])
    return _result(sums, attribute, kind, sweep.names, first, second, stride, group is None)


def _score_joints(sums: dict, obs: ObservationSet, frame: int, ids: np.ndarray, joints: list[int], estimate: np.ndarray,
                  present: np.ndarray, pairs: int) -> None:
    truth = obs.truth_joints[frame][ids][:, joints]  # (M, J, 2)
    visible = obs.truth_visible[frame][ids][:, joints]
    head = obs.head_size_px[frame][ids]
    predicted = estimate.reshape(len(ids), pairs, len(joints), 2)
    hit, counted, distance, measured = pckh_hits(predicted, np.isfinite(predicted).all(axis=-1), truth[:, None],
                                                 visible[:, None], head[:, None])
    sums["hit"] += hit.sum(axis=(0, 2))
    sums["count"] += float(counted[:, 0].sum())
    sums["error"] += np.where(measured, distance, 0.0).sum(axis=(0, 2))
    sums["measured"] += measured.sum(axis=(0, 2))
    raw = obs.raw_joints[frame][ids][:, joints]
    hit, _, distance, measured = pckh_hits(raw, present, truth, visible, head)
    sums["raw_hit"] += float(hit.sum())
    sums["raw_error"] += float(np.where(measured, distance, 0.0).sum())
    sums["raw_measured"] += float(measured.sum())


def _score_head(sums: dict, obs: ObservationSet, frame: int, ids: np.ndarray, estimate: np.ndarray, present: np.ndarray) -> None:
    truth = obs.truth_yaw[frame][ids]
    scored = np.isfinite(truth)
    truth, estimate, present = truth[scored], estimate[scored], present[scored]
    error = angular_error_rad(np.where(np.isfinite(estimate), estimate, truth[:, None] + np.pi), truth[:, None])
    sums["hit"] += (error <= PCO_THRESHOLD_RAD + 1e-12).sum(axis=0)
    sums["error"] += error.sum(axis=0)
    sums["measured"] += len(truth)
    sums["count"] += float(len(truth))
    raw = obs.raw_yaw[frame][ids][scored]
    raw_error = angular_error_rad(np.where(present, raw, truth + np.pi), truth)
    sums["raw_hit"] += float((raw_error <= PCO_THRESHOLD_RAD + 1e-12).sum())
    sums["raw_error"] += float(raw_error.sum())
    sums["raw_measured"] += float(len(truth))


def _result(sums: dict, attribute: str, kind: str, names: tuple[str, str], first: list, second: list, stride: int, head: bool) -> dict:
    if sums["count"] == 0:
        raise DettaError(f"no ground truth to score {attribute} against")
    shape = (len(first), len(second))
    quality = 100.0 * sums["hit"] / sums["count"]
    with np.errstate(invalid="ignore", divide="ignore"):
        offset = sums["error"] / sums["measured"]
    raw_quality = 100.0 * sums["raw_hit"] / sums["count"]
    raw_offset = sums["raw_error"] / sums["raw_measured"] if sums["raw_measured"] else None
    if head:
        offset, raw_offset = np.rad2deg(offset), None if raw_offset is None else float(np.rad2deg(raw_offset))
    quality_name, offset_name = ("pco", "mae_deg") if head else ("pckh", "offset_px")
    return {
        "attribute": attribute,
        "filter": kind,
        "stride": stride,
        "parameters": list(names),
        "first": [float(v) for v in first],
        "second": [float(v) for v in second],
        "metrics": {quality_name: quality.reshape(shape).tolist(), offset_name: offset.reshape(shape).tolist()},
        "raw": {quality_name: float(raw_quality), offset_name: raw_offset},
        "count": int(sums["count"]),
    }


def plot_heatmap(result: dict, path, metric: str | None = None, mark: tuple[float, float] | None = None) -> None:
    """Writes the improvement over raw of ``metric`` (default: PCKh or PCO) as a PNG heatmap: blue = better,
    red = worse, white = as raw (offsets: lower is better, so the sign is flipped). ``mark``: a parameter pair to
    ring (e.g. the paper's g, h)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import TwoSlopeNorm

    from detta_studio.files import atomic_output

    metric = metric or next(iter(result["metrics"]))
    if metric not in result["metrics"]:
        raise DettaError(f"metric {metric!r}: choose one of {', '.join(result['metrics'])}")
    values = np.asarray(result["metrics"][metric], dtype=float)
    raw = result["raw"][metric]
    lower_is_better = metric in ("offset_px", "mae_deg")
    improvement = (raw - values) if lower_is_better else (values - raw)
    limit = max(float(np.nanpercentile(np.abs(improvement), 75)), 1e-6)  # the extremes saturate, small gains show
    first, second = result["first"], result["second"]
    figure, axes = plt.subplots(figsize=(1.0 + 0.55 * len(second), 1.2 + 0.42 * len(first)))
    image = axes.imshow(improvement, cmap="RdBu", norm=TwoSlopeNorm(0.0, -limit, limit), origin="lower", aspect="auto")
    axes.set_xticks(range(len(second)), [f"{v:g}" for v in second])
    axes.set_yticks(range(len(first)), [f"{v:g}" for v in first])
    axes.set_xlabel(result["parameters"][1])
    axes.set_ylabel(result["parameters"][0])
    for (row, column), value in np.ndenumerate(improvement):
        axes.text(column, row, f"{value:+.1f}", ha="center", va="center", fontsize=6)
    if mark is not None and mark[0] in first and mark[1] in second:
        axes.add_patch(plt.Rectangle((second.index(mark[1]) - 0.5, first.index(mark[0]) - 0.5), 1, 1,
                                     fill=False, edgecolor="black", linewidth=2))
    unit = {"pckh": "PCKh pp", "pco": "PCO pp", "offset_px": "px", "mae_deg": "deg"}[metric]
    raw_text = "–" if raw is None else f"{raw:.2f}"
    axes.set_title(f"{result['attribute']}: {result['filter']} {metric} vs raw ({raw_text}), stride {result['stride']}", fontsize=9)
    figure.colorbar(image, ax=axes, label=f"improvement over raw ({unit})")
    figure.tight_layout()
    with atomic_output(path) as temporary:
        figure.savefig(temporary, dpi=120, format="png")
    plt.close(figure)


def format_sweep(result: dict, metric: str | None = None, mark: tuple[float, float] | None = None) -> str:
    """A few lines: raw, the best parameter pair, and the marked one (the current default)."""
    metric = metric or next(iter(result["metrics"]))
    values = np.asarray(result["metrics"][metric], dtype=float)
    lower_is_better = metric in ("offset_px", "mae_deg")
    best = np.unravel_index(np.nanargmin(values) if lower_is_better else np.nanargmax(values), values.shape)
    first_name, second_name = result["parameters"]
    first, second = result["first"], result["second"]
    raw = result["raw"][metric]
    lines = [f"{result['attribute']} {result['filter']} {metric}, stride {result['stride']}, {result['count']} scored values",
             f"raw: {'–' if raw is None else f'{raw:.2f}'}",
             f"best {first_name}={first[best[0]]:g} {second_name}={second[best[1]]:g}: {values[best]:.2f}"]
    if mark is not None and mark[0] in first and mark[1] in second:
        lines.append(f"default {first_name}={mark[0]:g} {second_name}={mark[1]:g}: {values[first.index(mark[0]), second.index(mark[1])]:.2f}")
    return "\n".join(lines)
