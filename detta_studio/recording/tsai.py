"""Tsai camera calibration files (the PETS 2009 ``View_00N.xml`` format): world ↔ image with radial distortion.

The model, with world points in millimetres:

* ``X_c = R · X_w + T``, ``R`` from the Euler angles ``rx, ry, rz`` (the matrix in :func:`rotation_matrix`);
* undistorted sensor point ``X_u = f · X_c / Z_c``, ``Y_u = f · Y_c / Z_c`` (``f`` = ``focal``, mm);
* distorted sensor point ``(X_d, Y_d)`` solves ``X_u = X_d · (1 + κ1 · r_d²)``, ``Y_u = Y_d · (1 + κ1 · r_d²)``,
  ``r_d² = X_d² + Y_d²``;
* pixel ``x = sx · X_d / dpx + cx``, ``y = Y_d / dy + cy``.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from detta_studio.errors import DettaError
from detta_studio.types import GroundPlane, Intrinsics


def rotation_matrix(rx: float, ry: float, rz: float) -> np.ndarray:
    """Tsai's world-to-camera rotation (3, 3) from Euler angles in radians."""
    sa, ca = np.sin(rx), np.cos(rx)
    sb, cb = np.sin(ry), np.cos(ry)
    sg, cg = np.sin(rz), np.cos(rz)
    return np.array([
        [cb * cg, cg * sa * sb - ca * sg, sa * sg + ca * cg * sb],
        [cb * sg, sa * sb * sg + ca * cg, ca * sb * sg - cg * sa],
        [-sb, cb * sa, ca * cb],
    ])


@dataclass(frozen=True)
class TsaiCamera:
    """A Tsai-calibrated camera. Lengths in millimetres, pixels for ``cx, cy``, image size in pixels."""

    width: int
    height: int
    focal_mm: float
    kappa1: float
    cx: float
    cy: float
    sx: float
    dpx: float
    dy: float
    rotation: np.ndarray  # (3, 3) world → camera
    translation_mm: np.ndarray  # (3,)

    @property
    def centre_mm(self) -> np.ndarray:
        """The optical centre in world coordinates, (3,) mm: ``-Rᵀ T``."""
        return -self.rotation.T @ self.translation_mm

    @property
    def right_axis_world(self) -> np.ndarray:
        """The camera's +x axis (image right) as a world direction, (3,) unit vector."""
        return self.rotation[0].copy()

    def world_to_image(self, points_mm: np.ndarray) -> np.ndarray:
        """(N, 3) world points, mm → (N, 2) pixels. Points behind the camera give NaN."""
        points = np.asarray(points_mm, dtype=np.float64).reshape(-1, 3)
        camera = points @ self.rotation.T + self.translation_mm
        with np.errstate(invalid="ignore", divide="ignore"):
            z = np.where(camera[:, 2] > 0, camera[:, 2], np.nan)
            undistorted = self.focal_mm * camera[:, :2] / z[:, None]
        radius_u = np.linalg.norm(undistorted, axis=1)
        radius_d = radius_u.copy()
        for _ in range(20):  # Newton on r_d + κ1 r_d³ = r_u, from r_d = r_u
            residual = radius_d + self.kappa1 * radius_d**3 - radius_u
            radius_d = radius_d - residual / (1.0 + 3.0 * self.kappa1 * radius_d**2)
        with np.errstate(invalid="ignore", divide="ignore"):
            scale = np.where(radius_u > 0, radius_d / radius_u, 1.0)
        distorted = undistorted * scale[:, None]
        return np.stack([self.sx * distorted[:, 0] / self.dpx + self.cx, distorted[:, 1] / self.dy + self.cy], axis=1)


    def pinhole_ground(self) -> tuple[Intrinsics, GroundPlane]:
        """The nearest camera of the project's model (types.py): pinhole intrinsics in pixels (focal ``f·sx/dpx``,
        ``f/dy``; the principal point), and the ground plane as the optical centre's height above the world's
        z = 0 plane (m) and the optical axis' tilt below the horizontal. Tsai's radial distortion and the camera's
        roll (the model has none) are left out: for PETS09-S2L1 View_001, 3° of roll and at most about 3 % of
        distortion at the image corners."""
        intrinsics = Intrinsics(self.focal_mm * self.sx / self.dpx, self.focal_mm / self.dy, self.cx, self.cy,
                                self.width, self.height)
        optical_axis_world = self.rotation[2]
        ground = GroundPlane(float(self.centre_mm[2]) / 1000.0, float(np.arcsin(-optical_axis_world[2])))
        return intrinsics, ground


def read_tsai_calibration(path: str | os.PathLike) -> TsaiCamera:
    """Reads a PETS-style Tsai calibration XML file; raises DettaError naming the file and what is wrong."""
    try:
        text = Path(path).read_text()
    except (OSError, UnicodeDecodeError) as error:
        raise DettaError(f"{path}: cannot read the calibration ({error})") from None
    return parse_tsai_calibration(text, str(path))


def parse_tsai_calibration(text: str, name: str = "calibration") -> TsaiCamera:
    """Parses the XML text of a PETS-style Tsai calibration (``Geometry``, ``Intrinsic``, ``Extrinsic`` elements).

    ``name`` (the file, or where the text came from) starts every DettaError message."""
    try:
        root = ElementTree.fromstring(text)
    except ElementTree.ParseError as error:
        raise DettaError(f"{name}: not a calibration XML ({error})") from None

    def attributes(tag: str, names: tuple[str, ...]) -> list[float]:
        element = root.find(tag)
        if element is None:
            raise DettaError(f"{name}: no <{tag}> element")
        try:
            return [float(element.attrib[attribute]) for attribute in names]
        except KeyError as error:
            raise DettaError(f"{name}: <{tag}> has no attribute {error.args[0]}") from None
        except ValueError as error:
            raise DettaError(f"{name}: <{tag}>: {error}") from None

    width, height, dpx, dy = attributes("Geometry", ("width", "height", "dpx", "dy"))
    focal, kappa1, cx, cy, sx = attributes("Intrinsic", ("focal", "kappa1", "cx", "cy", "sx"))
    tx, ty, tz, rx, ry, rz = attributes("Extrinsic", ("tx", "ty", "tz", "rx", "ry", "rz"))
    return TsaiCamera(int(width), int(height), focal, kappa1, cx, cy, sx, dpx, dy, rotation_matrix(rx, ry, rz),
                      np.array([tx, ty, tz]))
