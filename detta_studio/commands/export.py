"""Export a recording's annotations as MOTChallenge gt.txt, COCO keypoints, PoseTrack-style JSON or our JSON.

The formats, field by field, are in the README (section "Annotation files").
Examples:
  detta export /tmp/tud.mcap --format mot --out /tmp/tud-gt.txt
  detta export /tmp/tud.mcap --db /tmp/tud.sqlite --format coco --out /tmp/tud-coco.json
  detta export /tmp/tud.mcap --format coco --with-images --out /tmp/tud-coco/annotations.json
  detta export /tmp/tud.mcap --format json --skeletons-only --out /tmp/tud.skeletons.json
"""

from __future__ import annotations

import argparse

FORMATS = ("mot", "coco", "posetrack", "json")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recording", help="the annotated MCAP recording")
    parser.add_argument("--db", help="annotation database (default: REC.annotations.sqlite beside the recording)")
    parser.add_argument("--format", required=True, choices=FORMATS, help="file format")
    parser.add_argument("--out", required=True, help="file to write")
    parser.add_argument("--with-images", action="store_true",
                        help="coco/posetrack: also write the frames beside --out as <recording>/NNNNNN.jpg, where the "
                             "file's image names point (what COCO tools and `detta eval skeleton` open)")
    parser.add_argument("--skeletons-only", action="store_true",
                        help="only the rows with joints (a skeleton ground truth for `detta eval skeleton --annotations`)")


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace
    from pathlib import Path

    from annotator.formats import RecordingFacts, export_rows, write_frame_images
    from annotator.store import AnnotationStore, RecordingIdentity, default_db_path
    from detta_studio.errors import DettaError
    from detta_studio.files import check_outputs
    from detta_studio.recording.reader import Recording

    with Recording(args.recording) as recording:
        db = args.db or default_db_path(recording.path)
        if not Path(db).is_file():
            raise DettaError(f"{db}: no such annotation database (pass --db)")
        check_outputs({"--out": args.out}, [recording.path, db])
        with AnnotationStore(db, RecordingIdentity.of(recording)) as store:
            rows = store.all()
        if args.skeletons_only:
            rows = [r for r in rows if r.joints is not None]
            if not rows:
                raise DettaError(f"{db}: --skeletons-only: no row has joints")
        facts = RecordingFacts.of(recording)
        if args.with_images:
            if args.format not in ("coco", "posetrack"):
                raise DettaError(f"--with-images: only for --format coco or posetrack, not {args.format}")
            facts = replace(facts, image_names=write_frame_images(recording, Path(args.out).parent))
        export_rows(rows, facts, args.format, args.out)
    print(f"wrote {args.out} ({len(rows)} rows, {len({r.track_id for r in rows})} tracks, format {args.format})")
    if args.with_images:
        print(f"wrote {facts.frames} frames under {Path(args.out).parent / recording.path.stem}/")
    return 0
