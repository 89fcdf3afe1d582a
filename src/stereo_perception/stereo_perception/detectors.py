"""Target detectors: where the target is in one RGB image, to sub-pixel precision.

Pure OpenCV / numpy, no rclpy. Every detector takes an RGB (H, W, 3) uint8 image and returns a
:class:`Detection` or ``None`` when the target is absent. Pixel coordinates follow the pinhole
convention of ``K``: (u, v) = (column, row) with the centre of pixel (0, 0) at (0.0, 0.0).

Two detectors, chosen by the node parameter ``detector``:

* :class:`ColorBlobDetector` (``'color_blob'``): pixels inside an HSV box (hue range in
  degrees, wrapping through 0 deg for red), the largest connected blob, holes filled, centroid
  from the blob's image moments; a half-resolution pass first limits the work to where the
  colour is. Default: the saturated red sphere of ``docs/robot.md``.
* :class:`CheckerboardDetector` (``'checkerboard'``): ``cv2.findChessboardCorners`` and
  ``cv2.cornerSubPix`` on the inner corners; the target point is the board centre, mapped
  through the homography fitted to all corners (exact under perspective, unlike their mean).
"""

from dataclasses import dataclass, field
import math

import cv2
import numpy as np

__all__ = [
    'Detection',
    'ColorBlobDetector',
    'CheckerboardDetector',
    'DETECTORS',
    'make_detector',
    'check_rgb',
]


@dataclass(frozen=True)
class Detection:
    """One target found in one image.

    ``u``, ``v``: the target point (px). ``area``: blob pixels (colour) or the board's image
    area (px^2). ``touches_border``: part of the target may lie outside the image, so the point
    is biased (not used for triangulation). ``corners``: (N, 2) inner corners (checkerboard).
    ``radius``: equivalent-circle radius of the blob (px).
    """

    u: float
    v: float
    area: float
    touches_border: bool = False
    radius: float = 0.0
    corners: np.ndarray | None = field(default=None, repr=False, compare=False)

    @property
    def uv(self):
        """(2,) array of ``(u, v)`` px."""
        return np.array([self.u, self.v])


def check_rgb(image):
    """Return ``image`` as an RGB (H, W, 3) uint8 array, raising ``ValueError`` otherwise."""
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f'image must be RGB uint8 of shape (H, W, 3), got {image.dtype} '
                         f'{image.shape}')
    return image


def _fraction(value, name):
    if not (isinstance(value, (int, float)) and math.isfinite(value) and 0.0 <= value <= 1.0):
        raise ValueError(f'{name} must be in [0, 1], got {value!r}')
    return float(value)


class ColorBlobDetector:
    """The largest blob of one colour; its centroid from image moments (sub-pixel).

    Parameters
    ----------
    hue_min, hue_max : float
        Hue range, deg in [0, 360]. ``hue_min > hue_max`` wraps through 0 deg (red:
        340 -> 20). Too narrow a range loses the target's shaded rim and biases the centroid
        toward the lit side; too wide a range picks up orange or magenta background.
    saturation_min : float
        Minimum saturation in [0, 1]; rejects grey and white (floor, specular highlights).
    value_min : float
        Minimum value (brightness) in [0, 1]; rejects black, where hue is noise.
    min_area : float
        Smallest blob (px) that counts as the target; smaller ones are noise. A 0.04 m sphere
        at 3 m covers about 70 px on the reference cameras.
    """

    name = 'color_blob'
    #: Image encodings the detector can work on.
    encodings = ('rgb8', 'bgr8', 'rgba8', 'bgra8')

    def __init__(self, hue_min=340.0, hue_max=20.0, saturation_min=0.5, value_min=0.15,
                 min_area=6.0):
        for name, value in (('hue_min', hue_min), ('hue_max', hue_max)):
            if not (isinstance(value, (int, float)) and math.isfinite(value)
                    and 0.0 <= value <= 360.0):
                raise ValueError(f'{name} must be in [0, 360] deg, got {value!r}')
        if not (isinstance(min_area, (int, float)) and math.isfinite(min_area)
                and min_area >= 1.0):
            raise ValueError(f'min_area must be at least 1 px, got {min_area!r}')
        self.hue_min = float(hue_min)
        self.hue_max = float(hue_max)
        self.saturation_min = _fraction(saturation_min, 'saturation_min')
        self.value_min = _fraction(value_min, 'value_min')
        self.min_area = float(min_area)
        self._ranges = self._hsv_ranges()

    def _hsv_ranges(self):
        # OpenCV's 8-bit hue is deg / 2 in [0, 180). A range through 0 deg is two boxes.
        lo_sv = (int(math.ceil(255 * self.saturation_min)), int(math.ceil(255 * self.value_min)))
        h_lo = int(math.ceil(self.hue_min / 2.0))
        h_hi = min(int(math.floor(self.hue_max / 2.0)), 179)
        if self.hue_min <= self.hue_max:
            spans = [(h_lo, h_hi)]
        else:
            spans = [(h_lo, 179), (0, h_hi)]
        return [((a, *lo_sv), (b, 255, 255)) for a, b in spans if a <= b]

    def mask(self, image):
        """Binary mask (H, W) uint8 {0, 255} of the pixels of the target's colour."""
        hsv = cv2.cvtColor(np.ascontiguousarray(check_rgb(image)), cv2.COLOR_RGB2HSV)
        out = np.zeros(hsv.shape[:2], np.uint8)
        for lo, hi in self._ranges:
            out |= cv2.inRange(hsv, lo, hi)
        return out

    def detect(self, image):
        """The target's :class:`Detection` in an RGB image, or None when it is absent.

        A first pass on every second pixel and row finds where the colour is; the full-
        resolution pass then covers only that region (a blob thinner than 2 px can be missed).
        """
        image = check_rgb(image)
        height, width = image.shape[:2]
        coarse = cv2.findNonZero(self.mask(image[::2, ::2]))
        if coarse is None:
            return None
        cx, cy, cw, ch = cv2.boundingRect(coarse)
        x0, y0 = max(2 * cx - 2, 0), max(2 * cy - 2, 0)
        x1, y1 = min(2 * (cx + cw) + 2, width), min(2 * (cy + ch) + 2, height)
        mask = self.mask(image[y0:y1, x0:x1])
        count, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        if count < 2:
            return None
        best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        x, y, w, h, area = (int(s) for s in stats[best])
        if area < self.min_area:
            return None
        # Fill the blob's holes (a highlight, a thin occluder) inside its bounding box so they
        # cannot pull the centroid; moments of the filled outline give the sub-pixel centre.
        blob = (labels[y:y + h, x:x + w] == best).astype(np.uint8)
        contours, _ = cv2.findContours(blob, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        filled = np.zeros_like(blob)
        cv2.drawContours(filled, contours, -1, 1, thickness=cv2.FILLED)
        x, y = x + x0, y + y0
        m = cv2.moments(filled, binaryImage=True)
        if m['m00'] <= 0.0:
            return None
        border = x == 0 or y == 0 or x + w == width or y + h == height
        return Detection(u=x + m['m10'] / m['m00'], v=y + m['m01'] / m['m00'],
                         area=float(m['m00']), touches_border=bool(border),
                         radius=math.sqrt(m['m00'] / math.pi))


class CheckerboardDetector:
    """The centre of a printed checkerboard, from its sub-pixel inner corners.

    Parameters
    ----------
    cols, rows : int
        Inner corners per row and per column (a board of 7 x 5 squares has 6 x 4). A wrong
        count finds nothing.
    subpix_window : int
        Largest half size (px) of the ``cornerSubPix`` search window. The window is shrunk to
        0.4 of the board's image square size so neighbouring corners cannot pull the estimate.
    upscale : int
        The image is enlarged by this factor (bilinear) before the corner search:
        ``findChessboardCorners`` needs squares of about 10 px, which a 0.03 m square is only
        out to about 1 m on the reference cameras. 1 disables it.
    max_grid_error : float
        Largest RMS distance (in square sizes) of the corners from the homography of an ideal
        grid; a larger one is a false detection in a textured background.
    """

    name = 'checkerboard'
    encodings = ('rgb8', 'bgr8', 'rgba8', 'bgra8', 'mono8')

    def __init__(self, cols=6, rows=4, subpix_window=3, upscale=2, max_grid_error=0.1):
        for name, value in (('cols', cols), ('rows', rows)):
            if not (isinstance(value, int) and value >= 2):
                raise ValueError(f'{name} must be an integer >= 2, got {value!r}')
        if not (isinstance(subpix_window, int) and 1 <= subpix_window <= 20):
            raise ValueError(f'subpix_window must be an integer in [1, 20] px, '
                             f'got {subpix_window!r}')
        if not (isinstance(upscale, int) and 1 <= upscale <= 4):
            raise ValueError(f'upscale must be an integer in [1, 4], got {upscale!r}')
        if not (isinstance(max_grid_error, (int, float)) and math.isfinite(max_grid_error)
                and max_grid_error > 0.0):
            raise ValueError(f'max_grid_error must be positive, got {max_grid_error!r}')
        self.cols = cols
        self.rows = rows
        self.subpix_window = subpix_window
        self.upscale = upscale
        self.max_grid_error = float(max_grid_error)
        # Board coordinates (in squares) of the inner corners in OpenCV's row-major order.
        gx, gy = np.meshgrid(np.arange(cols, dtype=float), np.arange(rows, dtype=float))
        self._grid = np.stack([gx.ravel(), gy.ravel()], axis=1)
        self._centre = np.array([(cols - 1) / 2.0, (rows - 1) / 2.0, 1.0])
        self._criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.001)

    def detect(self, image):
        """The board centre's :class:`Detection` in an RGB image, or None when not found."""
        gray = cv2.cvtColor(check_rgb(image), cv2.COLOR_RGB2GRAY)
        s = self.upscale
        if s > 1:
            gray = cv2.resize(gray, None, fx=s, fy=s, interpolation=cv2.INTER_LINEAR)
        # No adaptive threshold and no fast check: on the small, crisp boards of 400 x 300
        # images the fast check misses most boards and adaptive thresholding finds false ones.
        found, corners = cv2.findChessboardCorners(gray, (self.cols, self.rows), flags=0)
        if not found or corners is None or len(corners) != self.cols * self.rows:
            return None
        grid = corners.reshape(self.rows, self.cols, 2)
        spacing = min(np.median(np.linalg.norm(np.diff(grid, axis=1), axis=2)),
                      np.median(np.linalg.norm(np.diff(grid, axis=0), axis=2)))
        win = int(max(1, min(self.subpix_window * s, math.floor(0.4 * spacing))))
        corners = cv2.cornerSubPix(gray, corners, (win, win), (-1, -1), self._criteria)
        # Back to the original pixels: bilinear resize maps x_up to (x_up + 0.5) / s - 0.5.
        corners = (corners.reshape(-1, 2).astype(float) + 0.5) / s - 0.5
        H, _ = cv2.findHomography(self._grid, corners, 0)
        if H is None:
            return None
        fit = cv2.perspectiveTransform(self._grid.reshape(-1, 1, 2), H).reshape(-1, 2)
        rms = math.sqrt(np.mean(np.sum((fit - corners) ** 2, axis=1)))
        if rms > self.max_grid_error * spacing / s:
            return None
        c = H @ self._centre
        if abs(c[2]) < 1e-12:
            return None
        hull = cv2.convexHull(corners.astype(np.float32))
        return Detection(u=float(c[0] / c[2]), v=float(c[1] / c[2]),
                         area=float(cv2.contourArea(hull)), touches_border=False,
                         radius=0.5 * float(spacing) / s * max(self.cols, self.rows),
                         corners=corners)


DETECTORS = {'color_blob': ColorBlobDetector, 'checkerboard': CheckerboardDetector}


def make_detector(name, **params):
    """A detector by name (``'color_blob'`` or ``'checkerboard'``) with its parameters."""
    try:
        cls = DETECTORS[name]
    except KeyError:
        raise ValueError(f'unknown detector {name!r}; choose one of {sorted(DETECTORS)}') from None
    return cls(**params)
