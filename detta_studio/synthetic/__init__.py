"""A procedurally rendered RGB-D recording of walking, looking and gesturing people, with exact ground truth.

The project's demo data and the test fixture of every stage: a hall seen from a robot's head camera (about 1.35 m
high, pitched slightly down, Asus-Xtion-like intrinsics), through which people walk along paths on the ground plane:
they enter from beyond the left or right edge of the view, stop, turn their heads, wave, point and
gesticulate, occlude one another and leave again. Everything is a function of :class:`SceneConfig` (its ``seed``).

How it is made:

* **Bodies** are articulated from ellipsoids and round cones (tapered capsules; :mod:`.raycast`): head with
  face, hair, nose and ears, neck, torso, pelvis, upper and lower arms, hands, thighs, shins, feet, sometimes a
  backpack. Every pixel is ray-cast against the primitives whose projected box covers it, into a per-person z-buffer
  (which also gives each person's pixels when rendered alone), then composited by depth over a static background
  rendered once (tiled floor, walls with windows, posters and doors, ceiling lights, pillars, furniture).
* **Motion** is planned per *visit* (:class:`VisitPlan`: waypoints, walking speed, stops with gestures, glances) and
  sampled per frame into a :class:`Motion`: smooth paths, a gait whose phase follows the distance walked, arm swing,
  head turns relative to the body within ±90°.
* **Ground truth** is computed from the same geometry: see :class:`SyntheticFrame` and
  :meth:`SyntheticScene.render` for the exact definitions (boxes, visibility, yaw, joints, head size).

Ids: every visit is one track id, numbered 1, 2, … in the order the visits begin. A person keeps the id while in
the scene, also while briefly out of view or occluded; a person who leaves the scene and comes back later (the
same appearance, which happens) is a new visit with a new id.

Modules: :mod:`.config` (:class:`SceneConfig`), :mod:`.people` (appearance, painters, the articulated body),
:mod:`.motion` (visit plans and their sampling), :mod:`.hall` (the static background), :mod:`.raycast` (the
renderer), :mod:`.scene` (rendering frames with ground truth, writing MCAP).
"""

from detta_studio.synthetic.config import RENDERER_VERSION, SceneConfig
from detta_studio.synthetic.motion import Glance, Motion, Stop, VisitPlan, random_plans, sample_motion
from detta_studio.synthetic.people import GESTURES, HEAD_PARTS, Appearance, Body, Part, PoseState, pose_body, random_appearance
from detta_studio.synthetic.scene import SyntheticFrame, SyntheticScene, render_synthetic_frame, write_synthetic_recording

__all__ = [
    "GESTURES",
    "HEAD_PARTS",
    "Appearance",
    "Body",
    "Glance",
    "Motion",
    "Part",
    "PoseState",
    "RENDERER_VERSION",
    "SceneConfig",
    "Stop",
    "SyntheticFrame",
    "SyntheticScene",
    "VisitPlan",
    "pose_body",
    "random_appearance",
    "random_plans",
    "render_synthetic_frame",
    "sample_motion",
    "write_synthetic_recording",
]
