"""Random viewing geometries with a target both cameras see: for accuracy tests and benchmarks.

Pure numpy, no rclpy and no simulator: a scene is head joint angles plus a target position in
base_link, drawn so that the target projects inside both images with a margin. Rendering the
scene is the caller's business (the simulator, or :func:`draw_sphere` for a quick synthetic
image).
"""

from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ['Scene', 'random_scene', 'draw_sphere']


@dataclass(frozen=True)
class Scene:
    """Head joints ``q`` (6,) rad, target ``point`` (3,) m in base_link, its ``range`` (m) from
    the midpoint of the two optical centres, and its true pixels ``uv`` ((2,), (2,)) px."""

    q: np.ndarray
    point: np.ndarray
    range: float
    uv: tuple


def random_scene(model, rng, range_min=0.6, range_max=3.0, margin=20.0, target_radius=0.04,
                 neck_fraction=0.8, eye_fraction=0.6, attempts=1000):
    """A random :class:`Scene`: neck and eye angles uniform within the given fractions of their
    ranges, the target at a uniform range (m) along a random ray of the left camera, and a
    sphere of ``target_radius`` (m) around it lying wholly inside both images with ``margin``
    px to spare."""
    lo, hi = model.lower, model.upper
    cam_l, cam_r = model.camera['left'], model.camera['right']
    for _ in range(attempts):
        q = np.empty(6)
        q[:2] = rng.uniform(neck_fraction * lo[:2], neck_fraction * hi[:2])
        q[2:] = rng.uniform(eye_fraction * lo[2:], eye_fraction * hi[2:])
        left, right = model.camera_poses(q)
        mid = 0.5 * (left[:3, 3] + right[:3, 3])
        r = rng.uniform(range_min, range_max)
        uv = rng.uniform([0.0, 0.0], [cam_l.width, cam_l.height])
        ray = left[:3, :3] @ np.linalg.solve(model.K['left'], [uv[0], uv[1], 1.0])
        ray /= np.linalg.norm(ray)
        # The point of the ray at distance r from the midpoint (the far intersection).
        o = left[:3, 3] - mid
        b = ray @ o
        disc = b * b - (o @ o - r * r)
        if disc < 0.0:
            continue
        point = left[:3, 3] + (-b + np.sqrt(disc)) * ray
        uv_l, uv_r = model.project_both(q, point)
        inside = True
        for uv, cam, pose in ((uv_l, cam_l, left), (uv_r, cam_r, right)):
            # Apparent radius of the sphere (px), a little generous off-axis.
            m = margin + 1.2 * cam.fx * target_radius / np.linalg.norm(point - pose[:3, 3])
            inside &= bool(np.all(np.isfinite(uv)) and m <= uv[0] <= cam.width - m
                           and m <= uv[1] <= cam.height - m)
        if not inside:
            continue
        if point[2] < 0.1:
            continue  # below the floor's reach of a target on a stand
        return Scene(q=q, point=point, range=float(r), uv=(uv_l, uv_r))
    raise RuntimeError(f'no visible scene found in {attempts} attempts')


def draw_sphere(uv, radius_px, size=(300, 400), rgb=(220, 20, 20), seed=0):
    """A synthetic RGB image: a textured grey-blue background and an anti-aliased disc of
    ``radius_px`` at sub-pixel ``uv`` (px)."""
    rng = np.random.default_rng(seed)
    h, w = size
    img = np.empty((h, w, 3), np.uint8)
    img[:] = (90, 110, 140)
    noise = rng.integers(-25, 26, size=(h, w, 1))
    img = np.clip(img.astype(int) + noise, 0, 255).astype(np.uint8)
    s = 256
    cv2.circle(img, (int(round(uv[0] * s)), int(round(uv[1] * s))), int(round(radius_px * s)),
               tuple(int(c) for c in rgb), thickness=-1, lineType=cv2.LINE_AA, shift=8)
    return img
