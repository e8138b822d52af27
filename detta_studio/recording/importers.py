"""Importers: a video file, a folder of images, a MOTChallenge sequence folder, a ROS bag or another tool's MCAP → an
MCAP recording.

Images go to ``/camera/color`` as ``foxglove.CompressedImage`` (JPEG files are copied byte for byte, anything else
is encoded once); a MOTChallenge ``det/det.txt`` becomes ``/detta/public_detections`` and ``gt/gt.txt`` the
``/detta/gt/tracks`` channel, one message per frame; a Tsai calibration file in ``calibration/*.xml`` (PETS 2009)
goes whole into the recording metadata (``detta.recording`` key ``tsai_calibration``). Frame i is logged at
``round(i * 1e9 / fps)`` ns, except a video file's frames, which keep their presentation times.
"""

from __future__ import annotations

import itertools
import math
import os
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from detta_studio.errors import DettaError
from detta_studio.files import check_input_file
from detta_studio.progress import progress as progress_bar
from detta_studio.recording import channels, motchallenge
from detta_studio.recording.reader import encoded_image_size, starts_as_mcap
from detta_studio.recording.writer import McapWriter
from detta_studio.types import Detections, GroundTruth, Tracks

IMAGE_SUFFIXES = {".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff"}
TSAI_CALIBRATION_KEY = "tsai_calibration"
"""Key in the ``detta.recording`` metadata holding a Tsai calibration's XML text (see :mod:`recording.tsai`)."""
VIDEO_SUFFIXES = {".avi", ".mp4", ".mkv", ".mov", ".webm", ".mpg", ".mpeg"}


def frame_time_ns(index: int, fps: float) -> int:
    """Timestamp of frame ``index`` at a constant frame rate, ns."""
    return int(round(index * 1e9 / fps))


def _image_files(folder: Path) -> list[Path]:
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise DettaError(f"{folder}: no image files ({', '.join(sorted(IMAGE_SUFFIXES))})")
    return files


def _encoded_images(files: list[Path], progress: bool) -> Iterator[tuple[bytes, str]]:
    """Yields (bytes, format) per image file, checking that all have the same size."""
    size = None
    for path in progress_bar(files, desc="import", enabled=progress):
        data = path.read_bytes()
        header_size = encoded_image_size(data)
        if path.suffix.lower() in (".jpg", ".jpeg") and header_size is not None:
            encoded, fmt = data, "jpeg"
        else:
            image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
            if image is None:
                raise DettaError(f"{path}: not a readable image")
            header_size = (image.shape[1], image.shape[0])
            encoded, fmt = cv2.imencode(".png", image)[1].tobytes(), "png"
        if size is None:
            size = header_size
        elif header_size != size:
            raise DettaError(f"{path}: image is {header_size[0]}x{header_size[1]}, earlier images are {size[0]}x{size[1]}")
        yield encoded, fmt


def video_frame_time_ns(capture: cv2.VideoCapture, index: int, fps: float, previous_ns: int | None) -> int:
    """Timestamp of frame ``index``, which ``capture`` just read, ns: its presentation time in the file (so a
    variable frame rate keeps its spacing), or ``index / fps`` where the file gives none (a time not after
    ``previous_ns``, the previous frame's)."""
    time_ns = int(round(capture.get(cv2.CAP_PROP_POS_MSEC) * 1e6))
    if index > 0 and time_ns <= previous_ns:
        return frame_time_ns(index, fps)
    return time_ns


def _video_frames(path: Path, fps: float, progress: bool) -> Iterator[tuple[int, bytes]]:
    """Yields (timestamp ns, JPEG bytes) of each frame of a video."""
    capture = cv2.VideoCapture(str(path))
    if not capture.isOpened():
        raise DettaError(f"{path}: not a readable video")
    total = int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) or None
    count, time_ns = 0, None
    with progress_bar(desc="import", total=total, enabled=progress) as bar:
        while True:
            ok, image = capture.read()
            if not ok:
                break
            time_ns = video_frame_time_ns(capture, count, fps, time_ns)
            count += 1
            bar.update()
            yield time_ns, cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 92])[1].tobytes()
    capture.release()
    if count == 0:
        raise DettaError(f"{path}: video has no decodable frames")


def _video_fps(path: Path) -> float:
    """The frame rate a video file states (0 when it states none); DettaError when it does not open."""
    capture = cv2.VideoCapture(str(path))
    if not capture.isOpened():
        raise DettaError(f"{path}: not a readable video (truncated, or a format OpenCV cannot open)")
    fps = capture.get(cv2.CAP_PROP_FPS)
    capture.release()
    return float(fps)


def check_fps(fps: float, where: str) -> float:
    """``fps`` when it is a usable frame rate, in (0, :data:`motchallenge.MAX_FPS`] frames/s; else DettaError
    naming ``where`` (the flag or file it came from)."""
    if not (math.isfinite(fps) and 0 < fps <= motchallenge.MAX_FPS):
        raise DettaError(f"{where} {fps:g}: expected a frame rate in (0, {motchallenge.MAX_FPS:g}] frames/s")
    return float(fps)


def import_video(source: str | os.PathLike, out: str | os.PathLike, fps: float | None = None, progress: bool = True) -> int:
    """Video file → MCAP. Returns the number of frames written."""
    source = check_input_file(source, "video file")
    if fps is None:
        fps = _video_fps(source)
        if not (math.isfinite(fps) and 0 < fps <= motchallenge.MAX_FPS):
            raise DettaError(f"{source}: the video does not state a usable frame rate ({fps:g}); pass --fps")
    fps = check_fps(fps, "--fps")
    with McapWriter(out) as writer:
        writer.write_metadata(channels.METADATA_RECORDING, {"source": "video", "path": str(source), "fps": fps})
        count = 0
        for time_ns, jpeg in _video_frames(source, fps, progress):
            writer.write_compressed_image(channels.COLOR, time_ns, jpeg, "jpeg")
            count += 1
    return count


def import_image_folder(source: str | os.PathLike, out: str | os.PathLike, fps: float = 25.0, progress: bool = True) -> int:
    """Folder of images (sorted by name) → MCAP. Returns the number of frames written."""
    source = Path(source)
    fps = check_fps(fps, "--fps")
    files = _image_files(source)
    with McapWriter(out) as writer:
        writer.write_metadata(channels.METADATA_RECORDING, {"source": "images", "path": str(source), "fps": fps})
        for index, (data, fmt) in enumerate(_encoded_images(files, progress)):
            writer.write_compressed_image(channels.COLOR, frame_time_ns(index, fps), data, fmt)
    return len(files)


def _find_video(folder: Path) -> Path | None:
    videos = sorted(p for p in folder.iterdir() if p.suffix.lower() in VIDEO_SUFFIXES)
    return videos[0] if videos else None


def motchallenge_images(source: str | os.PathLike, video: str | os.PathLike | None = None,
                        progress: bool = False) -> Iterator[tuple[bytes, str]]:
    """The frames of a MOTChallenge sequence folder as :func:`import_motchallenge` stores them, (encoded bytes,
    ``"jpeg"`` or ``"png"``) per frame, at most ``seqinfo.ini``'s length: from ``img1/`` (or the folder
    ``seqinfo.ini`` names; JPEG files as they are), else from ``video`` or a video file in the folder (each frame
    JPEG-encoded). DettaError when there are neither."""
    source = Path(source)
    info = motchallenge.read_seqinfo(source / "seqinfo.ini")
    image_dir = source / info.image_dir
    if image_dir.is_dir():
        return _encoded_images(_image_files(image_dir)[: info.length], progress)
    video_path = Path(video) if video else _find_video(source)
    if video_path is None:
        raise DettaError(f"{source}: no {info.image_dir}/ folder and no video; pass --video FILE")
    check_input_file(video_path, "video file")
    return itertools.islice(((jpeg, "jpeg") for _, jpeg in _video_frames(video_path, info.fps, progress)), info.length)


def import_motchallenge(
    source: str | os.PathLike, out: str | os.PathLike, video: str | os.PathLike | None = None, progress: bool = True
) -> int:
    """MOTChallenge sequence folder → MCAP with images, public detections and ground truth (where present).

    Frames come from ``img1/`` (or the folder ``seqinfo.ini`` names), else from ``video`` or a video file in the
    folder: the first ``seqLength`` of them; fewer is refused (nothing written). Returns the number of frames written.
    """
    source = Path(source)
    info = motchallenge.read_seqinfo(source / "seqinfo.ini")
    detections = motchallenge.read_detections(source / "det" / "det.txt") if (source / "det" / "det.txt").is_file() else None
    truth = motchallenge.read_ground_truth(source / "gt" / "gt.txt") if (source / "gt" / "gt.txt").is_file() else None
    images = motchallenge_images(source, video, progress)
    metadata = {"source": "motchallenge", "sequence": info.name, "path": str(source), "fps": info.fps}
    calibrations = sorted((source / "calibration").glob("*.xml")) if (source / "calibration").is_dir() else []
    if calibrations:  # a Tsai camera calibration (PETS 2009): kept whole, for ground-plane geometry later
        metadata[TSAI_CALIBRATION_KEY] = calibrations[0].read_text()
    count = 0
    with McapWriter(out) as writer:
        writer.write_metadata(channels.METADATA_RECORDING, metadata)
        for index, (data, fmt) in enumerate(images):
            if index >= info.length:
                break
            if index == 0 and encoded_image_size(data) not in (None, (info.width, info.height)):
                width, height = encoded_image_size(data)
                raise DettaError(f"{source}: images are {width}x{height}, seqinfo.ini says {info.width}x{info.height}")
            t = frame_time_ns(index, info.fps)
            writer.write_compressed_image(channels.COLOR, t, data, fmt)
            if detections is not None:
                frame_detections = detections.get(index, Detections.empty("public"))
                writer.write_json(channels.PUBLIC_DETECTIONS, t, channels.encode_detections(index, t, frame_detections))
            if truth is not None:
                frame_truth = truth.get(index, GroundTruth(Tracks.empty(), np.zeros(0), np.zeros(0, bool)))
                for topic, message in channels.encode_ground_truth(index, t, frame_truth).items():
                    writer.write_json(topic, t, message)
            count += 1
        if count < info.length:  # a wrong video or an incomplete img1/: its detections and truth would not line up
            frames_from = f"{info.image_dir}/" if (source / info.image_dir).is_dir() else "the video"
            raise DettaError(f"{source}: {frames_from} has {count} frames, seqinfo.ini says seqLength={info.length}")
    return count


def import_mcap(source: str | os.PathLike, out: str | os.PathLike, image_topic: str | None = None,
                depth_topic: str | None = None, progress: bool = True) -> int:
    """An MCAP of another tool (Foxglove, a ROS 2 writer) → a recording of one camera: the chosen (or discovered)
    colour topic on ``/camera/color`` (compressed frames copied as they are, raw ones JPEG-encoded), its paired depth
    on ``/camera/depth`` and the calibration, logged at the source's times. Returns the number of frames."""
    from detta_studio.recording.reader import Recording

    with Recording(source, image_topic=image_topic, depth_topic=depth_topic) as recording:
        if len(recording) == 0:
            raise DettaError(f"{source}: topic {recording.image_topic} holds no messages")
        with McapWriter(out) as writer:
            writer.write_metadata(channels.METADATA_RECORDING, {
                **recording.metadata.get(channels.METADATA_RECORDING, {}), "source": f"mcap {Path(source).name}",
                "image_topic": recording.image_topic, "depth_topic": recording.depth_topic or ""})
            if recording.intrinsics is not None:
                writer.write_calibration(channels.CALIBRATION, int(recording.timestamps_ns[0]), recording.intrinsics)
            records = recording.image_records()
            for frame in progress_bar(recording.frames(), desc="import", total=len(recording), enabled=progress):
                _, schema, channel, message = next(records)
                encoded = recording.encoded_image(message, schema, channel)
                if encoded is None:
                    writer.write_rgb(channels.COLOR, frame.timestamp_ns, frame.rgb)
                else:
                    data, fmt = encoded
                    writer.write_compressed_image(channels.COLOR, frame.timestamp_ns, data, "png" if "png" in fmt.lower() else "jpeg")
                if frame.depth is not None:
                    writer.write_depth(channels.DEPTH, frame.timestamp_ns, frame.depth)
        return len(recording)


def import_any(source: str | os.PathLike, out: str | os.PathLike, fps: float | None = None, video: str | None = None,
               progress: bool = True, image_topic: str | None = None, depth_topic: str | None = None) -> int:
    """Chooses the importer from what ``source`` is: a ROS bag (:mod:`recording.rosbag`), another MCAP file
    (:func:`import_mcap`; for both ``image_topic`` / ``depth_topic`` choose the topics), a MOTChallenge folder (has
    seqinfo.ini), an image folder, or a video file."""
    from detta_studio.recording import rosbag

    source = Path(source)
    if fps is not None:
        check_fps(fps, "--fps")
    if rosbag.is_ros_bag(source):
        return rosbag.import_ros_bag(source, out, image_topic, depth_topic, progress=progress)
    if source.is_file() and starts_as_mcap(source):
        return import_mcap(source, out, image_topic, depth_topic, progress=progress)
    if source.is_dir() and (source / "seqinfo.ini").is_file():
        return import_motchallenge(source, out, video=video, progress=progress)
    if source.is_dir():
        return import_image_folder(source, out, fps=25.0 if fps is None else fps, progress=progress)
    if source.is_file():
        return import_video(source, out, fps=fps, progress=progress)
    raise DettaError(f"{source}: no such file or folder")
