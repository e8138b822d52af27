"""The main job, on the bundled synthetic scene: render it, run every pipeline stage, write the outputs.

Needs no network and no other data. Without --no-serve it ends by serving the Rerun web viewer on 127.0.0.1
on the demo's results (until Ctrl-C). Examples:
  detta demo --out /tmp/detta-demo --no-serve
  detta demo --out /tmp/detta-demo --serve-port 9090
"""

from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="detta-demo", help="folder for the outputs (default ./detta-demo)")
    parser.add_argument("--no-serve", action="store_true", help="do not serve the viewer at the end")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.add_argument("--detector", default="depth", help="detector(s) for the tracking stage (default depth; depth,hog is slower)")
    parser.add_argument("--tracker", default="online", help="tracker for the tracking stage (default online; mdl is the paper's)")
    parser.add_argument("--serve-port", type=int, default=9090, help="port of the Rerun web viewer (default 9090; 0 = any)")
    parser.add_argument("--grpc-port", type=int, default=9876, help="port of the viewer's data server (default 9876; 0 = any)")


def run(args: argparse.Namespace) -> int:
    import shutil

    from detta_studio.files import atomic_output, check_outputs
    from detta_studio.recording.reader import Recording
    from detta_studio.synthetic.sample import sample_recording

    from detta_studio.errors import DettaError

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise DettaError(f"--out {out}: is a file; the demo writes a folder of outputs")
    check_outputs({"--out": out / "synthetic.mcap"})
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
    track_demo(recording_path, out, args.detector, args.tracker, not args.no_progress)
    results_path = out / "results.mcap"
    pipeline_demo(recording_path, out, args.detector, args.tracker, not args.no_progress)
    print(f"results: {results_path} (frames, detections, tracks, raw and filtered head and skeleton, ground truth, annotations)")
    from detta_studio.report.html import write_report

    print(f"report: {write_report(results_path, out / 'report.html')} (self-contained HTML: timing, scores, tables, plots)")
    print(f"outputs are in {out.resolve()}")
    if not args.no_serve:
        from detta_studio.viz.options import RerunOutput
        from detta_studio.viz.replay import show_in_rerun

        output = RerunOutput(out / "demo.rrd", serve=True, serve_port=args.serve_port, grpc_port=args.grpc_port,
                             recording_name="detta demo", live=False)
        show_in_rerun(results_path, output, not args.no_progress)
    return 0


def track_demo(recording_path: Path, out: Path, detector: str, tracker: str, progress: bool, sink=None) -> dict:
    """Detects and tracks the people of the recording, scores the tracks against its ground truth, writes
    ``tracks.txt`` (MOTChallenge format), ``tracking.json`` (scores) and ``tracking.png``; prints the scores.
    ``sink``: also gets every frame's result (e.g. the results MCAP)."""
    from dataclasses import asdict

    from detta_studio.detect import DetectionConfig
    from detta_studio.evaluate import mot
    from detta_studio.files import write_json
    from detta_studio.recording import motchallenge
    from detta_studio.recording.reader import Recording
    from detta_studio.track import TrackingConfig
    from detta_studio.runs.figure import tracking_figure
    from detta_studio.runs.tracking import track_recording

    with Recording(recording_path) as recording:
        run = track_recording(recording, detector, tracker, sink=sink, progress=progress)
        truth = recording.ground_truth()
        scores = mot.evaluate({"synthetic": (truth, run.tracks, len(recording))})
        tracking_figure(recording, run, truth, scores, out / "tracking.png", f"{detector} + {tracker} on the synthetic scene")
    motchallenge.write_tracks(out / "tracks.txt", run.tracks)
    config = {"detector": detector, "tracker": tracker, "detection": asdict(DetectionConfig()), "tracking": asdict(TrackingConfig())}
    write_json(out / "tracking.json", {"config": config, **scores})
    combined = scores["combined"]
    print(f"tracking ({detector} + {tracker}): MOTA {combined['MOTA']:.1f} %, IDF1 {combined['IDF1']:.1f} %, "
          f"HOTA {combined['HOTA']:.1f} %, IDS {combined['IDS']}, FP {combined['FP']}, FN {combined['FN']} "
          f"against the synthetic ground truth; {run.track_ids} track ids -> tracking.png, tracks.txt, tracking.json")
    return scores


def pipeline_demo(recording_path: Path, out: Path, detector: str, tracker: str, progress: bool) -> dict:
    """The full pipeline (detector, tracker, both analysis modules) with filtering at stride 2 → ``results.mcap``
    and ``stats.json`` (Hz per stage, quality against the ground truth); prints both. Returns the stats."""
    from detta_studio.evaluate.quality import evaluate_run, format_quality
    from detta_studio.files import write_json
    from detta_studio.pipeline import PipelineConfig, ScheduleConfig, format_stats

    config = PipelineConfig(detector=detector, tracker=tracker, schedule=ScheduleConfig(head_stride=2, skeleton_stride=2))
    report, quality = evaluate_run(recording_path, out / "results.mcap", config, progress)
    report["quality"] = quality
    write_json(out / "stats.json", report)
    print(f"pipeline: detector {config.detector}, tracker {config.tracker}, head {config.head}, skeleton {config.skeleton}, "
          f"filter {config.filter.kind}, stride 2")
    print(format_stats(report))
    print("quality against the ground truth (raw: frames a module ran; filtered: every frame, predictions included)")
    print(format_quality(quality))
    return report
