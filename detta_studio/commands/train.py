"""Train an analysis model: `head` (BiternionNet head orientation), `skeleton` (the GoogLeNet-17 heatmap net) or
`tinypose` (the small skeleton net distilled from `blazepose`).

`detta train head` without --data trains on the recipe of the shipped weights (PETS09-S2L1 walking-direction labels
plus synthetic scenes, see analyze/weights/MODEL_CARD.md), importing/rendering those recordings into recordings/
when missing. Output: the weights (.pt), an ONNX file beside them (.onnx) and, with --json, the report.

Examples:
  detta train head --out /tmp/head.pt --json /tmp/head.json
  detta train head --data recordings/pets09-s2l1.mcap --arch gcpr15 --loss cosine --epochs 8 --out /tmp/gcpr15.pt
  detta train skeleton --coco ../shared/data/posetrack18_sample/annotations/test_posetrack18_val.json --epochs 2 --input-px 128 --out /tmp/skeleton.pt
  detta train tinypose --label-cache /tmp/tinypose-labels --out /tmp/tinypose.onnx --json /tmp/tinypose.json

`detta train tinypose` without --data trains on the recipe of the shipped weights (PETS09-S2L1 frames < 500 with
`blazepose` as the teacher, synthetic seeds 1-6 with their ground truth; analyze/weights/TINYPOSE_MODEL_CARD.md).
Output: the ONNX graph the `tinypose` module runs (--out) and the training report beside it (same name, .json),
which the module and `detta eval skeleton` read (the evaluation refuses the recordings trained on).
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser, selected: str | None = None) -> None:
    """The models' parsers; when ``selected`` names one, only its flags are built."""
    from detta_studio.commands._options import add_nested_commands

    add_nested_commands(parser, "model", "MODEL", {
        "head": ("BiternionNet head orientation from head-yaw labels in recordings", _head_arguments),
        "skeleton": ("GoogLeNet-17 joint heatmaps from COCO-style keypoint files", _skeleton_arguments),
        "tinypose": ("the small skeleton net distilled from blazepose and synthetic ground truth", _tinypose_arguments),
    }, selected, description=__doc__)


def _head_arguments(head: argparse.ArgumentParser) -> None:
    head.add_argument("--data", action="append", metavar="REC",
                      help="MCAP recording with head labels (gt head channel, or gt tracks of walking people); "
                           "repeatable; default: the shipped weights' recipe")
    head.add_argument("--video", help="for the default recipe: PETS09-S2L1's video (default ~/.cache/detta/pets09/vtest.avi)")
    head.add_argument("--arch", default="fcn", choices=["fcn", "gcpr15"],
                      help="fcn: the DetTA ROS v2 fully convolutional net with κ (50x80 head-and-shoulders crops); "
                           "gcpr15: the GCPR'15 net of the DetTA paper (46x46 head crops), half the training time "
                           "(default fcn)")
    head.add_argument("--loss", default="vonmises", choices=["vonmises", "cosine"], help="biternion loss (default vonmises)")
    head.add_argument("--kappa", type=float, default=1.0, help="κ of the von Mises loss (default 1)")
    head.add_argument("--epochs", type=int, default=30, help="default 30")
    head.add_argument("--batch-size", type=int, default=64, help="default 64")
    head.add_argument("--lr", type=float, default=2e-3, help="peak learning rate (one-cycle schedule; default 2e-3)")
    head.add_argument("--val-fraction", type=float, default=0.2, help="share of each recording's persons held out (default 0.2)")
    head.add_argument("--frame-step", type=int, default=2, help="use every n-th frame of each recording (default 2)")
    head.add_argument("--seed", type=int, default=0, help="seed of the split, initialisation and augmentation (default 0)")
    head.add_argument("--out", default="biternion.pt", help="weights file to write (default ./biternion.pt); .onnx beside")
    _run_arguments(head, "write the training report as JSON")
    head.set_defaults(train=_train_head)


def _skeleton_arguments(skeleton: argparse.ArgumentParser) -> None:
    skeleton.add_argument("--coco", action="append", required=True, metavar="FILE",
                          help="COCO-style keypoint JSON (COCO, PoseTrack, the annotator's export); repeatable")
    skeleton.add_argument("--images", help="folder the files' image names are relative to (default: found beside the file)")
    skeleton.add_argument("--val", action="append", default=[], metavar="FILE", help="keypoint file scored after training (PCKh)")
    skeleton.add_argument("--input-px", type=int, default=256, help="crop size, a multiple of 16 (default 256)")
    skeleton.add_argument("--epochs", type=int, default=20, help="default 20")
    skeleton.add_argument("--batch-size", type=int, default=8, help="default 8")
    skeleton.add_argument("--lr", type=float, default=1e-3, help="Adam learning rate (default 1e-3)")
    skeleton.add_argument("--seed", type=int, default=0, help="default 0")
    skeleton.add_argument("--out", default="skeleton.pt", help="weights file to write (default ./skeleton.pt)")
    _run_arguments(skeleton, "write the training report as JSON")
    skeleton.set_defaults(train=_train_skeleton)


def _tinypose_arguments(tinypose: argparse.ArgumentParser) -> None:
    tinypose.add_argument("--data", action="append", metavar="REC",
                          help="MCAP recording with gt boxes (gt skeletons are the targets where present, else the "
                               "blazepose teacher's output); repeatable; default: the shipped weights' recipe")
    tinypose.add_argument("--video", help="for the default recipe: PETS09-S2L1's video (default ~/.cache/detta/pets09/vtest.avi)")
    tinypose.add_argument("--before-frame", type=int, default=500,
                          help="use only frames below this index of every recording (default 500: PETS09-S2L1's "
                               "later frames are test data); 0: all frames")
    tinypose.add_argument("--label-cache", metavar="DIR", help="keep / reuse each recording's samples (teacher labels) here")
    tinypose.add_argument("--epochs", type=int, default=2, help="default 2")
    tinypose.add_argument("--batch-size", type=int, default=32, help="default 32")
    tinypose.add_argument("--lr", type=float, default=3e-3, help="peak learning rate (one-cycle; default 3e-3)")
    tinypose.add_argument("--val-fraction", type=float, default=0.05, help="share of each recording's people held out (default 0.05)")
    tinypose.add_argument("--max-minutes", type=float, help="stop after the step in which this much time (minutes) has passed since the start")
    tinypose.add_argument("--seed", type=int, default=0, help="seed of the split, initialisation and augmentation (default 0)")
    tinypose.add_argument("--out", default="tinypose.onnx", help="ONNX file to write (default ./tinypose.onnx); the report beside it (.json)")
    _run_arguments(tinypose, "also write the training report here")
    tinypose.set_defaults(train=_train_tinypose)


def _run_arguments(parser: argparse.ArgumentParser, json_help: str) -> None:
    """The flags every trainer has: torch threads, the report as JSON, progress bars off."""
    parser.add_argument("--threads", type=int, default=2, help="torch threads (default 2)")
    parser.add_argument("--json", metavar="FILE", help=json_help)
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from detta_studio.files import check_outputs

    outputs = {"--out": args.out, "--json": args.json}
    if args.model == "head":
        outputs["--out (its .onnx)"] = Path(args.out).with_suffix(".onnx")
        inputs = [*(args.data or []), args.video]
    elif args.model == "tinypose":
        outputs["--out (its .json)"] = Path(args.out).with_suffix(".json")
        inputs = [*(args.data or []), args.video]
    else:
        inputs = [*args.coco, *args.val, args.images]
    check_outputs(outputs, inputs)  # before any training: a bad output path fails at once
    return args.train(args)


def _save(checkpoint: dict, report: dict, args: argparse.Namespace) -> None:
    import torch

    from detta_studio.files import atomic_output, write_json

    with atomic_output(args.out) as temporary:
        with open(temporary, "wb") as stream:
            torch.save(checkpoint, stream)
    print(f"wrote {args.out}")
    if args.json:
        write_json(args.json, report)
        print(f"wrote {args.json}")


def _train_head(args: argparse.Namespace) -> int:
    from pathlib import Path

    from detta_studio.analyze.head import build_net, export_onnx
    from detta_studio.errors import DettaError
    from detta_studio.files import atomic_output
    from detta_studio.training.head import HeadTrainConfig, default_head_recordings, format_report, train_head

    if args.epochs < 1 or args.batch_size < 1 or args.frame_step < 1 or not 0 <= args.val_fraction < 1:
        raise DettaError("--epochs, --batch-size and --frame-step must be >= 1, --val-fraction in [0, 1)")
    recordings = args.data or [str(p) for p in default_head_recordings(video=args.video, progress=not args.no_progress)]
    config = HeadTrainConfig(recordings=tuple(recordings), architecture=args.arch, loss=args.loss, kappa=args.kappa,
                             epochs=args.epochs, batch_size=args.batch_size, learning_rate=args.lr,
                             val_fraction=args.val_fraction, frame_step=args.frame_step, seed=args.seed,
                             threads=args.threads)
    checkpoint, report = train_head(config, progress=not args.no_progress)
    print(format_report(report))
    _save(checkpoint, report, args)
    onnx_path = Path(args.out).with_suffix(".onnx")
    with atomic_output(onnx_path) as temporary:
        export_onnx(build_net(checkpoint), temporary)
    print(f"wrote {onnx_path}")
    return 0


def _train_skeleton(args: argparse.Namespace) -> int:
    from detta_studio.errors import DettaError
    from detta_studio.training.skeleton import SkeletonTrainConfig, train_skeleton

    if args.epochs < 1 or args.batch_size < 1:
        raise DettaError("--epochs and --batch-size must be >= 1")
    config = SkeletonTrainConfig(files=tuple(args.coco), images=args.images, val_files=tuple(args.val),
                                 input_px=args.input_px, epochs=args.epochs, batch_size=args.batch_size,
                                 learning_rate=args.lr, seed=args.seed, threads=args.threads)
    checkpoint, report = train_skeleton(config, progress=not args.no_progress)
    print(f"{report['people']} people, {len(report['loss_per_epoch'])} epochs, final loss {report['loss_per_epoch'][-1]:.4f}, "
          f"{report['seconds']:.0f} s")
    for name in ("train_pckh", "val_pckh"):
        if name in report:
            groups = report[name]["pckh"]
            shown = "  ".join(f"{g} {v:.1f}" if v is not None else f"{g} -" for g, v in groups.items())
            print(f"{name.replace('_pckh', '')} PCKh@0.5 (%): {shown}")
    _save(checkpoint, report, args)
    return 0


def _train_tinypose(args: argparse.Namespace) -> int:
    from pathlib import Path

    from detta_studio.files import atomic_output, write_json
    from detta_studio.training.tinypose import TinyPoseTrainConfig, default_tinypose_recordings, train_tinypose
    from detta_studio.training.tinypose_net import export_onnx

    recordings = args.data or [str(p) for p in default_tinypose_recordings(video=args.video, progress=not args.no_progress)]
    config = TinyPoseTrainConfig(recordings=tuple(str(r) for r in recordings), before_frame=args.before_frame or None,
                                 label_cache=args.label_cache, epochs=args.epochs, batch_size=args.batch_size,
                                 learning_rate=args.lr, val_fraction=args.val_fraction, seed=args.seed,
                                 threads=args.threads, max_minutes=args.max_minutes)
    net, report = train_tinypose(config, progress=not args.no_progress)
    for entry in report["data"]:
        print(f"{entry['recording']}: {entry['samples']} crops of {entry['people']} people ({entry['present']} with a pose)")
    for name in ("train", "val"):
        scores = report[name]
        error = "-" if scores["joint_error_px"] is None else f"{scores['joint_error_px']:.2f} px"
        accuracy = "-" if scores["presence_accuracy"] is None else f"{100 * scores['presence_accuracy']:.1f} %"
        print(f"{name}: {scores['samples']} crops, joint error {error} (at 128 px), pose presence right {accuracy}")
    print(f"{report['epochs_run']} epochs, final loss {report['loss_per_epoch'][-1]:.4f}, {report['seconds']:.0f} s")
    with atomic_output(args.out) as temporary:
        export_onnx(net, temporary)
    print(f"wrote {args.out}")
    for path in filter(None, [Path(args.out).with_suffix(".json"), args.json]):
        write_json(path, report)
        print(f"wrote {path}")
    return 0
