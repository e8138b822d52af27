"""The speed side of free-flight: the analysis stage's throughput at each stride, measured by running it.

The analysis stage is everything per frame between tracking and the sinks: the schedulers, the analysis modules
on the scheduled crops, and the filters. Strides are measured in the same process, interleaved round by round
(1, 2, 3, 5, 1, 2, …; the best round per stride counts), on the same frames with the same stage instances, after a
short warm-up, so that the ratios hold on a shared, noisy machine.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np


WARMUP_FRAMES = 5
"""Frames run once before measuring (a module's first calls load and compile: 5-10 times the steady cost)."""


def freeflight_speed(recording, config, strides: tuple[int, ...] = (1, 2, 3, 5), frames: tuple[int, int | None] = (0, None),
                     stages=None, rounds: int = 1) -> dict:
    """``{"strides": {"1": {"hz", "ms_per_frame", "ms_per_analysis", "analyses_per_frame", "per_frame_cost_cv",
    "per_frame_analyses_cv"}, ...}, "speedup": {"2": hz(2) / hz(1), ...}}`` for the pipeline ``config`` (its
    strides replaced) over ``frames``.

    ``hz``: frames per second of analysis-stage time; ``per_frame_cost_cv``: coefficient of variation of the
    modules' time per frame (low = flat cost, what staggering is for); ``per_frame_analyses_cv``: the same for the
    number of crops analysed per frame (free of timing noise).
    """
    from detta_studio.pipeline import build_stages, run_pipeline

    stages = stages or build_stages(config, recording)
    start = frames[0]
    run_pipeline(recording, config, [], progress=False, stages=stages, frames=(start, start + WARMUP_FRAMES))  # first calls are slow
    best: dict[int, dict] = {}
    for _ in range(max(1, rounds)):
        for stride in strides:
            schedule = replace(config.schedule, head_stride=stride, skeleton_stride=stride)
            stats = run_pipeline(recording, replace(config, schedule=schedule), [], progress=False, stages=stages, frames=frames)
            seconds = stats.seconds["head"] + stats.seconds["skeleton"] + stats.seconds["filter"]
            per_frame = np.add(*[np.asarray(stats.per_frame_s[name] or [0.0] * stats.frames) for name in ("head", "skeleton")])
            counts = np.add(*[np.asarray(stats.per_frame_analyses[name] or [0] * stats.frames) for name in ("head", "skeleton")])
            analyses = int(counts.sum())
            measured = {
                "hz": stats.frames / seconds if seconds > 0 else None,
                "ms_per_frame": 1e3 * seconds / max(stats.frames, 1),
                "ms_per_analysis": 1e3 * float(per_frame.sum()) / analyses if analyses else None,
                "analyses_per_frame": analyses / max(stats.frames, 1),
                "per_frame_cost_cv": float(per_frame.std() / per_frame.mean()) if per_frame.mean() > 0 else None,
                "per_frame_analyses_cv": float(counts.std() / counts.mean()) if counts.mean() > 0 else None,
                "frames": stats.frames,
            }
            if stride not in best or (measured["hz"] or 0) > (best[stride]["hz"] or 0):
                best[stride] = measured
    base = best[strides[0]]["hz"] if strides and strides[0] == 1 else None
    return {
        "strides": {str(s): m for s, m in best.items()},
        "speedup": {str(s): (m["hz"] / base if base and m["hz"] else None) for s, m in best.items() if s != 1},
    }


def schedule_balance(track_ids_per_frame: list[np.ndarray], strides: tuple[int, ...] = (2, 3, 5)) -> dict:
    """How even the scheduler spreads the analyses over frames, without running any module:
    ``{"staggered": {"2": cv, ...}, "unstaggered": {...}}``, cv = coefficient of variation of the number of tracks
    analysed per frame for these per-frame live track ids."""
    from detta_studio.filters import FreeFlightScheduler

    result: dict = {"staggered": {}, "unstaggered": {}}
    for name, stagger in (("staggered", True), ("unstaggered", False)):
        for stride in strides:
            scheduler = FreeFlightScheduler(stride, stagger)
            counts = np.array([int(scheduler.select(ids).sum()) for ids in track_ids_per_frame], dtype=np.float64)
            result[name][str(stride)] = float(counts.std() / counts.mean()) if counts.mean() > 0 else None
    return result
