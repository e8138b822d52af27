"""The flags that describe a :class:`~detta_studio.pipeline.PipelineConfig`, read back into one, and the default
detector a recording's channels call for: shared by ``detta run``, ``detta batch`` (and its manifests) and the
benchmarks that take pipeline flags."""

from __future__ import annotations

import argparse
import dataclasses
import json


def add_pipeline_arguments(parser: argparse.ArgumentParser) -> None:
    """The flags that describe a :class:`PipelineConfig` (read back by :func:`pipeline_config_from_arguments`);
    ``detta batch`` takes the same ones."""
    from detta_studio.config_cli import add_config_arguments
    from detta_studio.filters import FilterConfig
    from detta_studio.pipeline import PipelineConfig, ScheduleConfig

    parser.add_argument("--head-options", default="{}", metavar="JSON", help="options of the head module, e.g. '{\"backend\": \"onnx\"}'")
    parser.add_argument("--skeleton-options", default="{}", metavar="JSON", help="options of the skeleton module")
    stages = parser.add_argument_group("stages")
    stages.add_argument("--detector", help="detector name, or names fused with NMS (e.g. hog,depth); default: from the "
                        "recording's channels: replay with public detections, depth with depth and calibration, else hog")
    add_config_arguments(stages, PipelineConfig,
                         skip=("detector", "head_options", "skeleton_options", "filter", "schedule", "detection", "tracking"))
    schedule = parser.add_argument_group("free-flight schedule")
    schedule.add_argument("--stride", type=int, help="the same stride for every module (shorthand for --head-stride N --skeleton-stride N)")
    add_config_arguments(schedule, ScheduleConfig)
    add_config_arguments(parser.add_argument_group("temporal filter"), FilterConfig)


def pipeline_config_from_arguments(args: argparse.Namespace):
    """The :class:`PipelineConfig` the flags describe (``--stride`` sets both module strides)."""
    from detta_studio.config_cli import config_from_arguments
    from detta_studio.errors import DettaError
    from detta_studio.filters import FilterConfig
    from detta_studio.pipeline import PipelineConfig, ScheduleConfig

    strides = {}
    if args.stride is not None:
        strides = {"head_stride": args.stride, "skeleton_stride": args.stride}
    options = module_options(args)
    try:
        schedule = config_from_arguments(ScheduleConfig, args, **strides)
        filter_config = config_from_arguments(FilterConfig, args)
    except ValueError as error:
        raise DettaError(str(error)) from None
    detector = args.detector or PipelineConfig.detector  # run() replaces the default by the recording's choice
    return config_from_arguments(PipelineConfig, args, filter=filter_config, schedule=schedule, detector=detector, **options)


def default_detector(recording) -> tuple[str, str]:
    """(detector name, why) for a recording when ``--detector`` is not given (:func:`detector_for_channels`)."""
    from detta_studio.recording import channels

    detector = detector_for_channels(public_detections=recording.has_topic(channels.PUBLIC_DETECTIONS),
                                     depth=recording.depth_topic is not None, calibration=recording.intrinsics is not None,
                                     ground_plane=recording.ground_plane is not None)
    why = {"replay": f"the recording has {channels.PUBLIC_DETECTIONS}",
           "depth": f"the recording has depth ({recording.depth_topic}), a calibration and a ground plane",
           "hog": "the recording has neither public detections nor depth with a calibration and a ground plane"}[detector]
    return detector, why


def detector_for_channels(*, public_detections: bool, depth: bool, calibration: bool, ground_plane: bool) -> str:
    """The default detector for what a recording holds: ``replay`` when it has public detections, ``depth`` when it
    has depth images, a camera calibration and a ground plane (what the depth detector needs), else ``hog``."""
    if public_detections:
        return "replay"
    if depth and calibration and ground_plane:
        return "depth"
    return "hog"


def with_default_detector(args: argparse.Namespace, config, recording):
    """``config`` with the detector :func:`default_detector` chooses for ``recording`` (the choice printed), unless
    ``--detector`` was given or the tracker takes the ground truth."""
    from detta_studio.pipeline import GROUND_TRUTH_TRACKER

    if args.detector is not None or config.tracker == GROUND_TRUTH_TRACKER:
        return config
    detector, why = default_detector(recording)
    print(f"detector: {detector} ({why}; choose another with --detector)")
    return dataclasses.replace(config, detector=detector)


def module_options(args: argparse.Namespace) -> dict:
    """``{"head_options": {...}, "skeleton_options": {...}}`` from the ``--head-options`` / ``--skeleton-options``
    JSON flags; DettaError naming the flag when one is not a JSON object."""
    return {name: options_flag(getattr(args, name), "--" + name.replace("_", "-"))
            for name in ("head_options", "skeleton_options")}


def options_flag(value: str, flag: str) -> dict:
    """A module's options from the JSON object given to ``flag``; DettaError naming the flag when it is not one."""
    from detta_studio.errors import DettaError

    try:
        options = json.loads(value)
    except json.JSONDecodeError as error:
        raise DettaError(f"{flag}: not JSON ({error})") from None
    if not isinstance(options, dict):
        raise DettaError(f"{flag}: expected a JSON object")
    return options
