"""The main job, on the bundled synthetic scene: render it, run every pipeline stage, write the outputs.

Needs no network and no other data. Example:
  detta demo --out /tmp/detta-demo --no-serve
"""

from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="detta-demo", help="folder for the outputs (default ./detta-demo)")
    parser.add_argument("--no-serve", action="store_true", help="do not serve the viewer at the end")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def run(args: argparse.Namespace) -> int:
    import shutil

    from detta_studio.files import atomic_output
    from detta_studio.recording.reader import Recording
    from detta_studio.recording.sample import sample_recording

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    sample = sample_recording(progress=not args.no_progress)
    recording_path = out / "synthetic.mcap"
    with atomic_output(recording_path) as temporary:
        shutil.copyfile(sample, temporary)
    with Recording(recording_path) as recording:
        info = recording.info
    print(f"recording: {recording_path} ({info.frame_count} frames {info.width}x{info.height}, "
          f"{info.duration_s:.1f} s, depth {'yes' if info.depth_topic else 'no'}, ground truth "
          f"{'yes' if any(c.topic.startswith('/detta/gt/') for c in info.channels) else 'no'})")
    _run_pipeline(recording_path, out, progress=not args.no_progress)
    print(f"outputs are in {out.resolve()}")
    return 0


def _run_pipeline(recording_path: Path, out: Path, progress: bool) -> None:
    """The full pipeline with filtering at stride 2 → results.mcap and stats.json; prints Hz and quality."""
    import json

    from detta_studio.evaluate.quality import evaluate_run, format_quality
    from detta_studio.files import atomic_output
    from detta_studio.pipeline import PipelineConfig, ScheduleConfig, format_stats

    config = PipelineConfig(schedule=ScheduleConfig(head_stride=2, skeleton_stride=2))
    report, quality = evaluate_run(recording_path, out / "results.mcap", config, progress)
    report["quality"] = quality
    with atomic_output(out / "stats.json") as temporary:
        temporary.write_text(json.dumps(report, indent=2) + "\n")
    print(f"pipeline: detector {config.detector}, tracker {config.tracker}, head {config.head}, skeleton {config.skeleton}, "
          f"filter {config.filter.kind}, stride 2")
    print(format_stats(report))
    print("quality against the ground truth (raw: frames a module ran; filtered: every frame, predictions included)")
    print(format_quality(quality))
