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
    parser.add_argument("--serve-port", type=int, default=9090, help="port of the Rerun web viewer (default 9090; 0 = any)")
    parser.add_argument("--grpc-port", type=int, default=9876, help="port of the viewer's data server (default 9876; 0 = any)")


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
    print(f"outputs are in {out.resolve()}")
    if not args.no_serve:
        from detta_studio.viz.options import RerunOutput
        from detta_studio.viz.replay import show_in_rerun

        results = out / "results.mcap"
        shown = results if results.is_file() else recording_path
        output = RerunOutput(out / "demo.rrd", serve=True, serve_port=args.serve_port, grpc_port=args.grpc_port,
                             recording_name=f"detta demo: {shown.name}")
        show_in_rerun(shown, output, not args.no_progress)
    return 0
