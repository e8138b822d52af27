"""Score an analysis module against ground truth, module in isolation (it is given the ground-truth boxes).

`head`: PCO@45°, mean absolute angular error (the paper's "offset") on a recording with head labels (gt head
channel, or walking direction from gt tracks); persons the model was trained on are left out and named.
`skeleton`: PCKh@0.5 per joint group (head/neck, shoulders, elbows, wrists) and mean pixel offset, on a recording
with gt skeletons or a COCO/PoseTrack keypoint file with its images.

Examples:
  detta eval head recordings/synthetic-seed0.mcap --json /tmp/head.json
  detta eval head recordings/pets09-s2l1.mcap --backend onnx
  detta eval skeleton ../shared/data/posetrack18_sample/annotations/test_posetrack18_val.json --json /tmp/skeleton.json
"""

from __future__ import annotations

import argparse
import json


def add_arguments(parser: argparse.ArgumentParser) -> None:
    targets = parser.add_subparsers(dest="target", metavar="TARGET", required=True)
    head = targets.add_parser("head", help="head orientation: PCO, mean angular error", description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    head.add_argument("recording", help="MCAP recording with head labels")
    head.add_argument("--module", default="biternion", help="head module (default biternion)")
    head.add_argument("--weights", help="weights from detta train head (default: the shipped ones of --arch)")
    head.add_argument("--arch", default="gcpr15", choices=["gcpr15", "fcn"], help="which shipped weights (default gcpr15)")
    head.add_argument("--backend", default="torch", choices=["torch", "onnx"], help="inference backend (default torch)")
    head.add_argument("--json", metavar="FILE", help="write the result as JSON")
    head.add_argument("--no-progress", action="store_true", help="no progress bars")
    head.set_defaults(evaluate=_eval_head)

    skeleton = targets.add_parser("skeleton", help="skeleton: PCKh per joint group, pixel offset", description=__doc__,
                                  formatter_class=argparse.RawDescriptionHelpFormatter)
    skeleton.add_argument("source", help="MCAP recording with gt skeletons, or a COCO-style keypoint JSON")
    skeleton.add_argument("--images", help="for a keypoint JSON: the folder its image names are relative to")
    skeleton.add_argument("--module", default="mediapipe", help="skeleton module: mediapipe | googlenet (default mediapipe)")
    skeleton.add_argument("--weights", help="googlenet: weights from detta train skeleton")
    skeleton.add_argument("--json", metavar="FILE", help="write the result as JSON")
    skeleton.add_argument("--no-progress", action="store_true", help="no progress bars")
    skeleton.set_defaults(evaluate=_eval_skeleton)


def run(args: argparse.Namespace) -> int:
    from detta_studio.files import atomic_output

    result = args.evaluate(args)
    if args.json:
        with atomic_output(args.json) as temporary:
            temporary.write_text(json.dumps(result, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0


def _eval_head(args: argparse.Namespace) -> dict:
    from detta_studio.analyze import make_head_module
    from detta_studio.evaluate.analysis import evaluate_head

    options = {"backend": args.backend, "architecture": args.arch}
    if args.weights:
        options["weights"] = args.weights
    module = make_head_module(args.module, options)
    training = getattr(module, "training", {})
    trained = set(training.get("split", {}).get("train_persons", []))
    result = evaluate_head(module, args.recording, trained, progress=not args.no_progress)
    result["module"] = {"name": args.module, **options, "weights": str(getattr(module, "weights_path", "")),
                        "trained_on": [d["recording"] for d in training.get("data", [])]}
    print(f"{result['recording']} ({result['label_method']}): {len(result['persons_scored'])} persons scored, "
          f"{len(result['persons_excluded_trained_on'])} left out (trained on)")
    if result["n"]:
        print(f"PCO@45 {result['pco']:.1f} %   mean angular error {result['mae_deg']:.1f} deg   "
              f"median {result['median_deg']:.1f} deg   n {result['n']}   skipped {result['skipped']}")
    return result


def _eval_skeleton(args: argparse.Namespace) -> dict:
    from pathlib import Path

    from detta_studio.analyze import make_skeleton_module
    from detta_studio.errors import DettaError
    from detta_studio.evaluate.analysis import evaluate_skeleton

    options = {"weights": args.weights} if args.weights else {}
    module = make_skeleton_module(args.module, options)
    trained_files = {Path(f).resolve() for f in getattr(module, "training", {}).get("config", {}).get("files", [])}
    if Path(args.source).resolve() in trained_files:
        raise DettaError(f"{args.source}: the model was trained on this file; evaluate on another one")
    result = evaluate_skeleton(module, args.source, args.images, progress=not args.no_progress)
    result["module"] = {"name": args.module, **options}
    groups = result["pckh"]
    print(f"{result['source']}: {result['people']} people in {result['frames']} frames, {result['skipped']} without a skeleton")
    print("PCKh@0.5 (%): " + "  ".join(f"{g} {v:.1f}" if v is not None else f"{g} -" for g, v in groups.items()))
    if result["offset_px"] is not None:
        print(f"mean offset {result['offset_px']:.1f} px over {result['n']} labelled joints")
    return result
