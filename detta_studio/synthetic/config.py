"""What determines a synthetic recording."""

from __future__ import annotations

from dataclasses import dataclass, fields

from detta_studio.types import GroundPlane, Intrinsics

RENDERER_VERSION = 2
"""Raised whenever a change to the renderer changes its output, so cached sample recordings are rendered again."""


@dataclass(frozen=True)
class SceneConfig:
    """Everything that determines a synthetic recording: the same config gives the same bytes."""

    seed: int = 0
    """Seeds every random choice (people, paths, noise)."""
    width: int = 640
    """Image width, pixels."""
    height: int = 480
    """Image height, pixels."""
    fps: float = 15.0
    """Frame rate, frames per second."""
    duration_s: float = 20.0
    """Length of the recording, seconds (``round(duration_s * fps)`` frames)."""
    people: int = 6
    """How many people are in the scene at a time: each walks visit after visit (pausing off-scene in between)."""
    camera_height_m: float = 1.35
    """Height of the optical centre above the floor, metres."""
    pitch_rad: float = 0.10
    """Downward tilt of the optical axis below the horizontal, radians."""
    fx: float = 525.0
    """Focal length along x, pixels (an Asus Xtion's colour camera at 640x480)."""
    fy: float = 525.0
    """Focal length along y, pixels."""
    max_depth_m: float = 9.5
    """Depth beyond this range is reported as unknown (0), metres."""
    jpeg_quality: int = 90
    """Quality of the colour frames' JPEG encoding, 1-100."""

    def __post_init__(self) -> None:
        limits = {
            "width": self.width >= 16,
            "height": self.height >= 16,
            "fps": self.fps > 0,
            "duration_s": self.duration_s >= 0,
            "people": self.people >= 0,
            "camera_height_m": 0.3 <= self.camera_height_m <= 3.0,
            "pitch_rad": abs(self.pitch_rad) <= 0.5,
            "fx": self.fx > 0,
            "fy": self.fy > 0,
            "max_depth_m": self.max_depth_m > 0.5,
            "jpeg_quality": 1 <= self.jpeg_quality <= 100,
        }
        for name, ok in limits.items():
            if not ok:
                raise ValueError(f"SceneConfig.{name} = {getattr(self, name)!r} is out of range")

    @property
    def frame_count(self) -> int:
        return int(round(self.duration_s * self.fps))

    @property
    def intrinsics(self) -> Intrinsics:
        """Pinhole intrinsics with the principal point at the image centre, no distortion."""
        return Intrinsics(self.fx, self.fy, self.width / 2.0, self.height / 2.0, self.width, self.height)

    @property
    def ground_plane(self) -> GroundPlane:
        return GroundPlane(self.camera_height_m, self.pitch_rad)

    @property
    def half_view_slope(self) -> float:
        """tan of half the horizontal field of view: a point at depth y is in view while |x| < slope · y."""
        return self.width / 2.0 / self.fx

    def timestamp_ns(self, index: int) -> int:
        """Capture time of frame ``index``: ``round(index · 1e9 / fps)`` ns."""
        return int(round(index * 1e9 / self.fps))

    def to_dict(self) -> dict[str, float | int]:
        return {f.name: getattr(self, f.name) for f in fields(self)}
