"""Batch throughput: the same short synthetic recordings through a serial loop, then Ray with 1 and 2 workers.

All three in one run, each recording run by the same function (:func:`detta_studio.batch.task.run_recording`, the
pipeline with the given flags, results MCAP and stats written): the serial loop in this process, one after the
other, with the thread pools of a 1-CPU task (OpenCV, torch and, by default here, ONNX Runtime at 1 thread); then as Ray tasks on a new local cluster of 1 worker, and of 2. Times run from the first submission to the
last result (the cluster's start-up is reported on its own). ``overhead_per_task_s`` = (Ray with 1 worker −
serial) / recordings: what Ray adds per task (scheduling, arguments, a fresh worker process and its imports),
also put against the processing time of a 30 s recording at the measured seconds per frame. ``noop_task_s``: the
round trip of an empty task on a warm worker. ``processing_s``: the pipeline's own seconds summed over the
recordings in each run (what the tasks spent inside the pipeline, the rest being start-up and scheduling).
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

RECORDING_30S = 30.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from detta_studio.pipeline_options import add_pipeline_arguments

    parser.add_argument("--recordings", type=int, default=8, help="synthetic recordings (default 8)")
    parser.add_argument("--duration", type=float, default=2.0, help="seconds per recording (default 2)")
    parser.add_argument("--people", type=int, default=2, help="people per recording (default 2)")
    add_pipeline_arguments(parser)
    # The synthetic scene has depth (HOG alone would dominate); one ONNX Runtime thread per task, as each declares 1 CPU.
    parser.set_defaults(detector="depth", head_options='{"threads": 1}')


def _noop() -> None:
    return None


def _ray_run(jobs: list, workers: int) -> tuple[float, float, float, float]:
    """(cluster start s, batch s, the tasks' summed processing s, no-op task round trip s) on a new local cluster of
    ``workers``."""
    import ray

    from detta_studio.batch.cluster import connected
    from detta_studio.batch.driver import run_batch
    from detta_studio.errors import DettaError

    start = time.perf_counter()
    with connected(workers=workers):
        started = time.perf_counter()
        report = run_batch(jobs, progress=False)
        seconds = time.perf_counter() - started
        if report["failed"]:
            raise DettaError(f"bench batch: {report['failed']} recordings failed on Ray")
        noop = ray.remote(_noop)
        ray.get([noop.remote() for _ in range(workers)])  # warm
        tick = time.perf_counter()
        for _ in range(20):
            ray.get(noop.remote())
        noop_s = (time.perf_counter() - tick) / 20
    return started - start, seconds, report["processing_s"], noop_s


def run(args: argparse.Namespace) -> dict:
    from dataclasses import replace

    import cv2
    import torch

    from detta_studio.batch.task import RecordingJob, run_recording
    from detta_studio.pipeline_options import pipeline_config_from_arguments
    from detta_studio.errors import DettaError
    from detta_studio.synthetic import SceneConfig, write_synthetic_recording

    if args.recordings < 1 or args.duration <= 0:
        raise DettaError("--recordings must be >= 1 and --duration > 0")
    config = pipeline_config_from_arguments(args)
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="detta-bench-batch-") as folder:
        folder = Path(folder)
        scene = SceneConfig(duration_s=args.duration, people=args.people)
        paths = []
        for seed in range(1, args.recordings + 1):
            path = folder / "in" / f"seed{seed}.mcap"
            write_synthetic_recording(path, replace(scene, seed=seed), progress=False)
            paths.append(path)

        def jobs(run_name: str) -> list:
            return [RecordingJob(p.stem, str(p), config, str(folder / run_name / p.stem)) for p in paths]

        cv2.setNumThreads(1)  # the thread pools of a 1-CPU Ray task (see batch.driver.recording_task; OpenMP, for torch)
        torch.set_num_threads(1)
        tick = time.perf_counter()
        serial_stats = [run_recording(job) for job in jobs("serial")]
        serial_s = time.perf_counter() - tick
        frames = sum(stats["frames"] for stats in serial_stats)
        ray_s, start_s, processing_s, noop_s = {}, {}, {"serial": sum(stats["seconds"] for stats in serial_stats)}, {}
        for workers in (1, 2):
            key = str(workers)
            start_s[key], ray_s[key], processing_s[key], noop_s[key] = _ray_run(jobs(f"ray{workers}"), workers)
    overhead = (ray_s["1"] - serial_s) / args.recordings
    seconds_per_frame = serial_s / frames
    recording_30s = RECORDING_30S * scene.fps * seconds_per_frame
    return {
        "serial_s": serial_s,
        "ray": ray_s,
        "speedup_2_vs_1": ray_s["1"] / ray_s["2"],
        "overhead_per_task_s": overhead,
        "recordings": args.recordings,
        "frames": frames,
        "seconds_per_frame": seconds_per_frame,
        "recording_30s_s": recording_30s,
        "overhead_share_of_30s_recording": overhead / recording_30s,
        "processing_s": processing_s,
        "noop_task_s": noop_s["1"],
        "cluster_start_s": start_s,
        "load_average": {"before": list(load_before), "after": list(os.getloadavg())},
        "config": config.to_json(),
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, {platform.python_version()}, {time.strftime('%Y-%m-%d %H:%M')}",
    }


def format_table(result: dict) -> str:
    ray_s = result["ray"]
    before, after = result["load_average"]["before"][0], result["load_average"]["after"][0]
    return "\n".join([
        f"{result['recordings']} recordings, {result['frames']} frames ({result['seconds_per_frame'] * 1e3:.0f} ms/frame serial)",
        f"{'run':<16}{'seconds':>9}{'cluster start s':>17}",
        f"{'serial loop':<16}{result['serial_s']:>9.1f}{'':>17}",
        f"{'ray, 1 worker':<16}{ray_s['1']:>9.1f}{result['cluster_start_s']['1']:>17.1f}",
        f"{'ray, 2 workers':<16}{ray_s['2']:>9.1f}{result['cluster_start_s']['2']:>17.1f}",
        f"pipeline seconds summed over the recordings: serial {result['processing_s']['serial']:.1f}, 1 worker "
        f"{result['processing_s']['1']:.1f}, 2 workers {result['processing_s']['2']:.1f}",
        f"speed-up 2 vs 1 worker: {result['speedup_2_vs_1']:.2f}x (target >= 1.7x)",
        f"overhead per task: {result['overhead_per_task_s']:.2f} s = {100 * result['overhead_share_of_30s_recording']:.1f} % of a "
        f"30 s recording's {result['recording_30s_s']:.0f} s (target <= 5 %); empty task round trip {result['noop_task_s'] * 1e3:.1f} ms",
        f"load average (1 min) {before:.1f} before, {after:.1f} after, on {result['machine']}",
    ])
