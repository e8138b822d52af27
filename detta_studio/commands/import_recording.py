"""Import a video file, an image folder, a MOTChallenge sequence folder, a ROS bag or another tool's MCAP into an MCAP
recording.

ROS bags: ROS 1 .bag files and ROS 2 bags (.db3 or .mcap storage files, or a bag folder with metadata.yaml); a colour
image topic (Image or CompressedImage), a depth image topic and CameraInfo become a recording. Another MCAP (Foxglove,
several cameras): the camera chosen with --image-topic (default: the one with most frames), its depth and calibration.

Examples:
  detta import ../shared/data/mot15/TUD-Campus --out recordings/tud-campus.mcap
  detta import ../shared/data/mot15/PETS09-S2L1 --video ~/.cache/detta/pets09/vtest.avi --out recordings/pets.mcap
  detta import clip.mp4 --out clip.mcap
  detta import run.bag --out run.mcap --image-topic /camera/rgb/image_raw
  detta import two-cameras.mcap --out rear.mcap --image-topic /rear/image
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("source", help="video file, folder of images, MOTChallenge sequence folder (has seqinfo.ini), ROS "
                        "bag, or MCAP file")
    parser.add_argument("--out", required=True, help="MCAP file to write")
    parser.add_argument("--fps", type=float, help="frame rate for an image folder (default 25) or a video (default: the "
                        "rate it states); in (0, 10000]")
    parser.add_argument("--video", help="MOTChallenge sequence without img1/: take the frames from this video")
    parser.add_argument("--image-topic", help="ROS bag or MCAP: the colour image topic (default: a bag's first one, an "
                        "MCAP's with most frames)")
    parser.add_argument("--depth-topic", help="ROS bag or MCAP: the depth image topic (default: the first one; '' for none)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from detta_studio.files import check_outputs
    from detta_studio.recording.importers import import_any

    check_outputs({"--out": args.out}, [args.source, args.video])
    count = import_any(args.source, args.out, fps=args.fps, video=args.video, progress=not args.no_progress,
                       image_topic=args.image_topic, depth_topic=args.depth_topic)
    print(f"wrote {args.out} ({count} frames)")
    return 0
