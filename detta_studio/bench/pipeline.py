"""Whole-pipeline speed, serial against pipelined (overlapped stages), per stride, in the same run.

Two recordings: TUD-Campus (MOTChallenge, imported into a temporary MCAP; its public detections replayed, the
``online`` tracker) and the synthetic scene of seed 0 (the depth detector, ``online``). For each stride (both
modules at that stride) the serial run (:func:`~detta_studio.pipeline.run_pipeline` with ``workers=None``) and the
pipelined one (``workers=--workers``) alternate on the same frames, each mode with stage instances of its own (built
as ``detta run`` builds them: :func:`~detta_studio.pipeline.build_stages`), after one warm-up run of each; the best
of ``--rounds`` counts. Sinks: the results MCAP (with annotated images), as ``detta run``.

Per stride: ``serial_hz`` and ``pipelined_hz`` (frames / wall seconds, end to end), ``latency_ms_p50`` /
``latency_ms_p95`` (pipelined: from the start of a frame's reading to the end of its sinks), ``stages_ms`` (serial:
each stage's ms per frame, not overlapped). Beside the strides, ``cores_used`` per stride and mode: CPU seconds of
the process per wall second — near the share of the machine the run got (on a machine busy with other work,
overlapping cannot use a core that is not free) — and ``other_cores``: the cores the rest of the machine kept busy
meanwhile (Linux ``/proc/stat``; None elsewhere). Only where that is well below ``cores - 1`` during the pipelined
run does it have a second core to overlap on.
"""

from __future__ import annotations

import argparse
import platform
import tempfile
import time
from pathlib import Path

from detta_studio.analyze import DEFAULT_SKELETON_MODULE

STRIDES = (1, 2, 3, 5)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--strides", type=int, nargs="+", default=list(STRIDES), help="strides (default 1 2 3 5)")
    parser.add_argument("--frames", type=int, help="only the first N frames of each recording (default all)")
    parser.add_argument("--rounds", type=int, default=1, help="rounds of serial + pipelined per stride; the best counts (default 1)")
    parser.add_argument("--workers", type=int, default=2, help="module threads and instances of each analysis module in the pipelined run (default 2)")
    parser.add_argument("--head", default="biternion", help="head module (default biternion; none = off)")
    parser.add_argument("--skeleton", default=DEFAULT_SKELETON_MODULE,
                        help=f"skeleton module (default {DEFAULT_SKELETON_MODULE}; none = off)")
    parser.add_argument("--recordings", nargs="+", default=["TUD-Campus", "synthetic-seed0"],
                        choices=["TUD-Campus", "synthetic-seed0"], help="which recordings (default both)")


def _recording_setups(names: list[str], directory: Path) -> dict[str, tuple[Path, str]]:
    """Name → (MCAP path, detector)."""
    from detta_studio.errors import DettaError
    from detta_studio.paths import SHARED_DATA

    setups = {}
    if "TUD-Campus" in names:
        from detta_studio.recording.importers import import_any

        source = SHARED_DATA / "mot15" / "TUD-Campus"
        if not source.is_dir():
            raise DettaError(f"{source}: TUD-Campus not found (the shared data)")
        path = directory / "TUD-Campus.mcap"
        import_any(source, path, progress=False)
        setups["TUD-Campus"] = (path, "replay")
    if "synthetic-seed0" in names:
        from detta_studio.synthetic.sample import sample_recording

        setups["synthetic-seed0"] = (sample_recording(progress=False), "depth")
    return setups


def _machine_busy_s() -> float | None:
    """CPU seconds all processes of the machine have spent busy since boot (``/proc/stat``), or None."""
    import os

    try:
        with open("/proc/stat") as stat:
            ticks = [int(value) for value in stat.readline().split()[1:9]]
    except (OSError, ValueError):
        return None
    idle = ticks[3] + ticks[4]  # idle, iowait
    return (sum(ticks) - idle) / os.sysconf("SC_CLK_TCK")


def _measure(path: Path, detector: str, args: argparse.Namespace, results_dir: Path) -> dict:
    from dataclasses import replace

    from detta_studio.pipeline import PipelineConfig, ScheduleConfig, build_stages, run_pipeline
    from detta_studio.recording.reader import Recording
    from detta_studio.recording.results import McapResultsSink

    base = PipelineConfig(detector=detector, tracker="online", head=args.head, skeleton=args.skeleton)
    strides: dict[str, dict] = {}
    cores: dict[str, dict] = {}
    others: dict[str, dict] = {}
    with Recording(path) as recording:
        frames = (0, args.frames)
        modes = {"serial": None, "pipelined": args.workers}
        stages = {mode: build_stages(base, recording, workers) for mode, workers in modes.items()}

        def run(config: PipelineConfig, mode: str) -> dict:
            cpu_start, busy_start, wall_start = time.process_time(), _machine_busy_s(), time.perf_counter()
            with McapResultsSink(results_dir / "results.mcap", recording, config.to_json()) as sink:
                stats = run_pipeline(recording, config, [sink], progress=False, stages=stages[mode], frames=frames,
                                     workers=modes[mode])
            cpu, busy, wall = time.process_time() - cpu_start, _machine_busy_s(), time.perf_counter() - wall_start
            others = None if busy is None or busy_start is None else max(0.0, (busy - busy_start - cpu) / wall)
            return stats.to_json() | {"cores_used": cpu / wall, "other_cores": others}

        for mode in modes:
            run(base, mode)  # warm-up: the modules' first calls load and compile
        for stride in args.strides:
            config = replace(base, schedule=ScheduleConfig.every(stride))
            best: dict[str, dict] = {}
            for _ in range(max(1, args.rounds)):
                for mode in modes:
                    report = run(config, mode)
                    if mode not in best or (report["hz"] or 0) > (best[mode]["hz"] or 0):
                        best[mode] = report
            serial, pipelined = best["serial"], best["pipelined"]
            cores[str(stride)] = {mode: best[mode]["cores_used"] for mode in best}
            others[str(stride)] = {mode: best[mode]["other_cores"] for mode in best}
            strides[str(stride)] = {
                "serial_hz": serial["hz"],
                "pipelined_hz": pipelined["hz"],
                "latency_ms_p50": pipelined["latency_ms"]["p50"],
                "latency_ms_p95": pipelined["latency_ms"]["p95"],
                "stages_ms": {name: stage["ms_per_frame"] for name, stage in serial["stages"].items()},
            }
    return {"strides": strides, "frames": serial["frames"], "cores_used": cores, "other_cores": others}


def run(args: argparse.Namespace) -> dict:
    import numpy as np

    from detta_studio.errors import DettaError

    if not args.strides or min(args.strides) < 1:
        raise DettaError("--strides: positive integers")
    if args.frames is not None and args.frames < 2:
        raise DettaError("--frames must be >= 2")
    if args.workers < 1 or args.rounds < 1:
        raise DettaError("--workers and --rounds must be >= 1")
    with tempfile.TemporaryDirectory(prefix="detta-bench-pipeline-") as temporary:
        directory = Path(temporary)
        setups = _recording_setups(args.recordings, directory)
        recordings = {name: _measure(path, detector, args, directory) | {"detector": detector}
                      for name, (path, detector) in setups.items()}
    return {
        "recordings": recordings,
        "modules": {"head": args.head, "skeleton": args.skeleton},
        "workers": args.workers,
        "rounds": args.rounds,
        "machine": f"{platform.machine()}, Python {platform.python_version()}, numpy {np.__version__}",
    }


def format_table(result: dict) -> str:
    modules = result["modules"]
    lines = [f"end-to-end Hz, serial against pipelined ({result['workers']} instances per module); head {modules['head']}, "
             f"skeleton {modules['skeleton']}; latency of the pipelined run; stage ms/frame of the serial run",
             f"{'recording':<16} {'stride':>6} {'serial Hz':>10} {'pipelined':>10} {'×':>6} {'p50 ms':>8} {'p95 ms':>8}  stages ms"]
    for name, recording in result["recordings"].items():
        for stride, cells in recording["strides"].items():
            ratio = cells["pipelined_hz"] / cells["serial_hz"] if cells["serial_hz"] and cells["pipelined_hz"] else None
            stages = " ".join(f"{stage} {ms:.1f}" for stage, ms in cells["stages_ms"].items() if ms >= 0.05)
            lines.append(f"{name:<16} {stride:>6} {cells['serial_hz'] or 0:>10.2f} {cells['pipelined_hz'] or 0:>10.2f} "
                         f"{'–' if ratio is None else f'{ratio:.2f}':>6} {cells['latency_ms_p50'] or 0:>8.1f} "
                         f"{cells['latency_ms_p95'] or 0:>8.1f}  {stages}")
        cores, others = recording.get("cores_used", {}).get("1"), recording.get("other_cores", {}).get("1")
        if cores:
            line = f"{'':<16} stride 1: cores used serial {cores['serial']:.2f}, pipelined {cores['pipelined']:.2f}"
            if others and None not in others.values():
                line += f"; the rest of the machine meanwhile {others['serial']:.2f}, {others['pipelined']:.2f}"
            lines.append(line)
    lines.append("target: pipelined >= 1.4 × serial at stride 1")
    return "\n".join(lines)
