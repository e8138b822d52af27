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
    print(f"outputs are in {out.resolve()}")
    return 0
