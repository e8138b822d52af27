"""Real-time replay: recordings played at their recorded rate with a latency budget; the deadline scheduler's
latency, drops, strides and quality next to fixed strides that cost no more.

Per recording and budget, ``detta run REC --realtime --budget-ms B`` in-process (the results MCAP written as the
command writes it, to a temporary folder): target and achieved Hz, latency from a frame's arrival until its results
have left (p50 / p95 / max), frames dropped by the queue, the scheduler's effective stride per module (1 / the share
of confirmed track-frames it analysed; ``locked_share``: the share of frames it was phase-locked onto a
staggered stride) and the quality reached against ground truth (filtered head PCO at 45°,
filtered mean PCKh@0.5, tracks matched to the ground truth by IoU ≥ 0.5, scored on the frames the run processed).
Then the same pipeline runs offline with fixed strides that cost no more: per module the smallest integer stride
at which the fixed (staggered) schedule, replayed on the tracker's confirmed tracks of the recording, analyses no
more track-frames than the deadline scheduler did (a fixed stride analyses every new track at once, so this stride
can be longer than the effective one; when even that costs more, the longest stride, and the counts say so). Both runs' analysed track-frames per module (``analysed``,
``fixed_stride_quality.analysed``) show the costs side by side.

The real-time figures depend on the machine's load; the **equal-cost comparison** (``equal_cost``) does not: on
the synthetic scene, with the ground-truth tracks and with the online tracker, the modules' stride-1 observations
are cached and replayed (:mod:`detta_studio.live.replay`) with fixed modelled costs (:func:`modelled_costs`), and
per fixed stride 2, 3, 5 the deadline scheduler is given, frame by frame, the modelled time the fixed stride spent
(``quality`` beside ``fixed_stride_quality``: only the choice of tracks differs) and, as a real-time run has it,
one budget for every frame costing no more in total (``constant_budget_quality``).

``--repeats N`` runs each real-time replay N times (rows with ``repeat`` 0…N−1): one run's drops and latency
depend on what else the machine did meanwhile, so each row notes the 1-minute load average before and after it
(``load_average_1min``).

Recordings: ``synthetic`` — the synthetic scene, seed 0, with ``--people`` people at a time (default 12, rendered
into ``recordings/`` on first use; the demo's own seed-0 scene has 6), depth detector + online tracker;
``tud-campus`` — MOTChallenge TUD-Campus imported from the shared data into a temporary file, its public
detections (``replay``) + online tracker (ground truth has boxes only: no head or skeleton quality).
"""

from __future__ import annotations

import argparse
import itertools
import math
import os
import platform
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from detta_studio.paths import RECORDINGS_DIR, SHARED_DATA

BUDGETS_MS = (66.0, 33.0)
EQUAL_COST_STRIDES = (2, 3, 5)
EQUAL_COST_TRACKERS = ("gt", "online")
RECORDINGS = ("synthetic", "tud-campus")
SYNTHETIC_PEOPLE = 12


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--budgets", default=",".join(f"{b:g}" for b in BUDGETS_MS), help="latency budgets, ms (default 66,33)")
    parser.add_argument("--recordings", default=",".join(RECORDINGS), help="comma-separated: synthetic, tud-campus (default both)")
    parser.add_argument("--people", type=int, default=SYNTHETIC_PEOPLE, help=f"people at a time in the synthetic scene (default {SYNTHETIC_PEOPLE})")
    parser.add_argument("--duration", type=float, default=20.0, help="seconds of the synthetic scene (default 20)")
    parser.add_argument("--data", default=str(SHARED_DATA / "mot15"), help="MOTChallenge 2015 folder holding TUD-Campus")
    parser.add_argument("--repeats", type=int, default=1, help="real-time runs per recording and budget (default 1)")
    parser.add_argument("--no-fixed", action="store_true", help="skip the fixed-stride runs")
    parser.add_argument("--no-equal-cost", action="store_true", help="skip the equal-cost replay over cached observations")


def synthetic_recording(people: int, duration_s: float, directory: Path = RECORDINGS_DIR) -> Path:
    """``recordings/synthetic-seed0-people<N>-<D>s.mcap``, rendered if missing or from an older renderer."""
    from detta_studio.synthetic import SceneConfig
    from detta_studio.synthetic.sample import rendered_recording

    path = Path(directory) / f"synthetic-seed0-people{people}-{duration_s:g}s.mcap"
    return rendered_recording(path, SceneConfig(seed=0, people=people, duration_s=duration_s), progress=False)


def _quality(quality: dict) -> dict:
    """Filtered head PCO and mean PCKh from an :class:`AttributeQualitySink` result (None where not scored)."""
    head, skeleton = quality["head"], quality["skeleton"]
    return {"pco": head["filtered"]["pco"] if head else None,
            "pckh_mean": skeleton["filtered"]["pckh"]["mean"] if skeleton else None}


def realtime_run(path: Path, config, budget_ms: float, stages, folder: Path) -> dict:
    """One real-time replay of ``path``: the real-time report, the pipeline's stage times and the quality."""
    from detta_studio.evaluate.quality import AttributeQualitySink
    from detta_studio.live.realtime import RealtimeConfig, results_sink, run_realtime
    from detta_studio.live.sources import RecordingSource
    from detta_studio.recording.reader import Recording

    needs_depth = "depth" in config.detector
    quality = AttributeQualitySink()
    source = RecordingSource(path, depth=needs_depth)
    with Recording(path) as recording, results_sink(folder / f"{path.stem}-{budget_ms:g}ms.mcap", recording, config) as results:
        stats, live = run_realtime(source, config, RealtimeConfig(budget_ms), [results, quality], recording, stages,
                                   announce=lambda line: None)
    report = live.to_json()
    report["stages_ms"] = {name: stage["ms_per_frame"] for name, stage in stats.to_json()["stages"].items()}
    report["quality"] = _quality(quality.result())
    return report


def fixed_run(path: Path, config, strides: dict[str, int | None], stages) -> dict:
    """The pipeline offline with fixed strides (None = that module never runs): the quality reached and the
    track-frames each module analysed (its cost)."""
    from detta_studio.evaluate.quality import AttributeQualitySink
    from detta_studio.pipeline import ScheduleConfig, Stages, run_pipeline
    from detta_studio.recording.reader import Recording

    quality = AttributeQualitySink()
    schedule = ScheduleConfig(head_stride=strides.get("head") or 1, skeleton_stride=strides.get("skeleton") or 1)
    fixed_stages = Stages(stages.detector, stages.tracker, stages.head if strides.get("head") else None,
                          stages.skeleton if strides.get("skeleton") else None)
    with Recording(path) as recording:
        stats = run_pipeline(recording, replace(config, schedule=schedule), [quality], progress=False, stages=fixed_stages)
    return {**_quality(quality.result()), "analysed": dict(stats.analysed)}


def confirmed_tracks(path: Path, config, stages) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per frame (track ids, confirmed mask) of the pipeline's tracker on ``path`` (no analysis modules)."""
    from detta_studio.pipeline import Stages, run_pipeline
    from detta_studio.recording.reader import Recording
    from detta_studio.types import TrackState

    frames = []

    class Collect:
        def write(self, result) -> None:
            frames.append((result.tracks.ids, result.tracks.state == TrackState.CONFIRMED))

    with Recording(path) as recording:
        run_pipeline(recording, config, [Collect()], progress=False, stages=Stages(stages.detector, stages.tracker, None, None))
    return frames


def stride_costing_at_most(frames: list[tuple[np.ndarray, np.ndarray]], analyses: int, start: int) -> int | None:
    """The smallest stride >= ``start`` at which the fixed (staggered) schedule analyses at most ``analyses``
    track-frames over ``frames`` (found by bisection: the count falls as the stride grows); the number of frames
    when even analysing each new track once costs more; None for 0 analyses."""
    from detta_studio.filters import FreeFlightScheduler

    def cost(stride: int) -> int:
        scheduler = FreeFlightScheduler(stride)
        return sum(int(scheduler.select(ids, None, confirmed).sum()) for ids, confirmed in frames)

    if analyses <= 0:
        return None
    low, high = max(start, 1), max(len(frames), start, 1)
    if cost(high) > analyses:
        return high
    while low < high:
        middle = (low + high) // 2
        if cost(middle) <= analyses:
            high = middle
        else:
            low = middle + 1
    return low


def modelled_costs():
    """The fixed module costs of the equal-cost replay: the head 2 ms per call + 1 ms per crop, the skeleton 27 ms
    per crop (about what ``detta bench analysis`` measured for ``head.onnx`` and ``skeleton.blazepose`` at batch 1;
    each module is planned on its own budget, so only the ratio of per-call to per-crop cost matters)."""
    from detta_studio.live.deadline import CostModel

    return {"head": CostModel(0.002, 0.001), "skeleton": CostModel(0.0, 0.027)}


def equal_cost_rows(path: Path, people: int) -> list[dict]:
    """The equal-cost comparison on the synthetic recording ``path``, per tracker of :data:`EQUAL_COST_TRACKERS`
    and stride of :data:`EQUAL_COST_STRIDES` (the stride-1 observations are cached under ``recordings/cache``)."""
    from detta_studio.evaluate.observations import recording_observations
    from detta_studio.live.replay import confirmed_mask, equal_cost_comparison

    rows = []
    for tracker in EQUAL_COST_TRACKERS:
        observations, results, _ = recording_observations(path, replace(_config("synthetic"), tracker=tracker), progress=False)
        eligible = confirmed_mask(results, observations)
        by_stride: dict[int, dict] = {}
        for cell in equal_cost_comparison(observations, eligible, modelled_costs(), EQUAL_COST_STRIDES):
            row = by_stride.setdefault(cell["stride"], {
                "recording": "synthetic", "people_max": people, "tracks": tracker, "stride": cell["stride"],
                "quality": {}, "fixed_stride_quality": {}, "constant_budget_quality": {}, "analyses": {}, "cost_ms": {},
                "constant_budget_ms": {}})
            key = "pco" if cell["module"] == "head" else "pckh_mean"
            row["quality"][key] = cell["deadline"]["quality"]
            row["fixed_stride_quality"][key] = cell["fixed"]["quality"]
            row["constant_budget_quality"][key] = cell["deadline_constant"]["quality"]
            row["analyses"][cell["module"]] = {"deadline": cell["deadline"]["analyses"], "fixed": cell["fixed"]["analyses"],
                                               "constant_budget": cell["deadline_constant"]["analyses"]}
            row["cost_ms"][cell["module"]] = {"deadline": cell["deadline"]["cost_ms"], "fixed": cell["fixed"]["cost_ms"],
                                              "constant_budget": cell["deadline_constant"]["cost_ms"]}
            row["constant_budget_ms"][cell["module"]] = cell["deadline_constant"]["budget_ms"]
        rows.extend(by_stride.values())
    return rows


def _config(name: str):
    from detta_studio.pipeline import PipelineConfig

    detector = "depth" if name == "synthetic" else "replay"
    return PipelineConfig(detector=detector, tracker="online", head="biternion")


def run(args: argparse.Namespace) -> dict:
    from detta_studio.errors import DettaError
    from detta_studio.pipeline import build_stages
    from detta_studio.recording.importers import import_motchallenge
    from detta_studio.recording.reader import Recording

    budgets = [float(b) for b in args.budgets.split(",") if b.strip()]
    if args.repeats < 1:
        raise DettaError("--repeats: at least 1")
    names = [n.strip() for n in args.recordings.split(",") if n.strip()]
    unknown = sorted(set(names) - set(RECORDINGS))
    if unknown:
        raise DettaError(f"--recordings: unknown {', '.join(unknown)} (choose from {', '.join(RECORDINGS)})")
    runs, equal_cost = [], []
    with tempfile.TemporaryDirectory(prefix="detta-bench-realtime-") as temporary:
        folder = Path(temporary)
        for name in names:
            if name == "synthetic":
                path = synthetic_recording(args.people, args.duration)
            else:
                sequence = Path(args.data) / "TUD-Campus"
                if not (sequence / "img1").is_dir():
                    raise DettaError(f"{sequence}: TUD-Campus is absent (--data names the MOTChallenge 2015 folder)")
                path = folder / "tud-campus.mcap"
                import_motchallenge(sequence, path, progress=False)
            config = _config(name)
            with Recording(path) as recording:
                stages = build_stages(config, recording)
                people = max((len(truth.tracks) for truth in recording.ground_truth().values()), default=0)
            if name == "synthetic" and not args.no_equal_cost:
                equal_cost = equal_cost_rows(path, people)
            tracks = confirmed_tracks(path, config, stages)
            for budget, repeat in itertools.product(budgets, range(args.repeats)):
                load_before = os.getloadavg()[0]
                report = realtime_run(path, config, budget, stages, folder)
                scheduler = report["scheduler"]
                strides = {module: stride_costing_at_most(tracks, scheduler[module]["analysed"],
                                                          math.ceil((scheduler[module]["effective_stride"] or 1) - 1e-9))
                           for module in ("head", "skeleton")}
                row = {
                    "recording": name,
                    "people_max": people,
                    "budget_ms": budget,
                    "repeat": repeat,
                    "load_average_1min": {"before": load_before, "after": os.getloadavg()[0]},
                    "target_hz": report["target_hz"],
                    "achieved_hz": report["achieved_hz"],
                    "latency_ms": report["latency_ms"],
                    "frames": report["frames"],
                    "dropped_frames": report["dropped_frames"],
                    "over_budget_frames": report["over_budget_frames"],
                    "effective_stride": {m: scheduler[m]["effective_stride"] for m in ("head", "skeleton")},
                    "share": {m: scheduler[m]["share"] for m in ("head", "skeleton")},
                    "locked_share": {m: scheduler[m]["locked_share"] for m in ("head", "skeleton")},
                    "analysed": {m: scheduler[m]["analysed"] for m in ("head", "skeleton")},
                    "cost_ms": {m: scheduler[m]["cost"] for m in ("head", "skeleton")},
                    "stages_ms": report["stages_ms"],
                    "quality": report["quality"],
                    "fixed_strides": strides,
                    "fixed_stride_quality": None if args.no_fixed else fixed_run(path, config, strides, stages),
                }
                runs.append(row)
    return {"machine": f"{platform.machine()}, Python {platform.python_version()}, numpy {np.__version__}", "runs": runs,
            "equal_cost": equal_cost,
            "modelled_costs_ms": {module: cost.to_json() for module, cost in modelled_costs().items()}}


def format_table(result: dict) -> str:
    from detta_studio.evaluate.quality import format_number

    header = (f"{'recording':<11} {'budget':>6} {'load':>5} {'target':>6} {'Hz':>5} {'p50':>6} {'p95':>6} {'max':>6} {'drop':>4} "
              f"{'stride h/s':>11} {'PCO':>5} {'PCKh':>5} {'fixed h/s':>9} {'PCO':>5} {'PCKh':>5}")
    lines = ["real-time replay (latency ms; quality %: filtered head PCO@45°, mean PCKh@0.5; fixed = strides costing no more)", header]
    for row in result["runs"]:
        latency, stride, fixed = row["latency_ms"], row["effective_stride"], row["fixed_strides"]
        quality, fixed_quality = row["quality"], row["fixed_stride_quality"] or {"pco": None, "pckh_mean": None}
        fixed_text = f"{fixed['head'] or '–'}/{fixed['skeleton'] or '–'}"
        lines.append(f"{row['recording']:<11} {row['budget_ms']:>6g} {format_number(row['load_average_1min']['before']):>5} {format_number(row['target_hz']):>6} {format_number(row['achieved_hz']):>5} "
                     f"{format_number(latency['p50']):>6} {format_number(latency['p95']):>6} {format_number(latency['max']):>6} {row['dropped_frames']:>4} "
                     f"{format_number(stride['head'], 2) + '/' + format_number(stride['skeleton'], 1):>11} {format_number(quality['pco']):>5} "
                     f"{format_number(quality['pckh_mean']):>5} {fixed_text:>9} {format_number(fixed_quality['pco']):>5} {format_number(fixed_quality['pckh_mean']):>5}")
    if result.get("equal_cost"):
        lines += ["", "equal modelled cost, replayed over cached stride-1 observations (quality %; deadline = the fixed "
                  "stride's cost frame by frame; constant = one budget per frame, no more in total)",
                  f"{'tracks':<7} {'stride':>6} {'PCO fixed':>9} {'deadline':>8} {'constant':>8} {'PCKh fixed':>10} "
                  f"{'deadline':>8} {'constant':>8} {'analyses h/s fixed':>18} {'deadline':>9} {'constant':>9}"]
        for row in result["equal_cost"]:
            fixed, deadline, constant = row["fixed_stride_quality"], row["quality"], row["constant_budget_quality"]
            counts = {kind: "/".join(str(row["analyses"][m][kind]) for m in ("head", "skeleton") if m in row["analyses"])
                      for kind in ("fixed", "deadline", "constant_budget")}
            lines.append(f"{row['tracks']:<7} {row['stride']:>6} {format_number(fixed.get('pco')):>9} {format_number(deadline.get('pco')):>8} "
                         f"{format_number(constant.get('pco')):>8} {format_number(fixed.get('pckh_mean')):>10} {format_number(deadline.get('pckh_mean')):>8} "
                         f"{format_number(constant.get('pckh_mean')):>8} {counts['fixed']:>18} {counts['deadline']:>9} {counts['constant_budget']:>9}")
    lines.append(f"machine: {result['machine']}")
    return "\n".join(lines)
