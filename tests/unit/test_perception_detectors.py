"""Detectors on synthetic images: sub-pixel centroid, red's hue wrap-around, absence, noise."""

import cv2
import numpy as np
import pytest

from stereo_perception.detectors import (CheckerboardDetector, ColorBlobDetector, Detection,
                                         make_detector)
from stereo_perception.scenes import draw_sphere


def hsv_disc(hue_deg, uv=(200.3, 150.7), radius=8.0):
    """An image with a saturated disc of the given hue (deg)."""
    hsv = np.uint8([[[int(round(hue_deg / 2.0)) % 180, 240, 220]]])
    rgb = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0, 0]
    return draw_sphere(uv, radius, rgb=tuple(int(c) for c in rgb))


@pytest.mark.parametrize('radius', [3.0, 6.0, 15.0])
def test_centroid_is_sub_pixel_on_random_positions(radius):
    rng = np.random.default_rng(7)
    det = ColorBlobDetector()
    errors = []
    for i in range(30):
        uv = rng.uniform([40, 40], [360, 260])
        d = det.detect(draw_sphere(uv, radius, seed=i))
        assert d is not None
        errors.append(np.hypot(d.u - uv[0], d.v - uv[1]))
        # Anti-aliased rim pixels are still red enough: the blob is about half a pixel wider.
        assert d.area == pytest.approx(np.pi * (radius + 0.5) ** 2, rel=0.2)
    # Anti-aliased edges binarised at the threshold: a quantisation error well below a pixel.
    assert np.median(errors) < 0.1 and max(errors) < 0.3


@pytest.mark.parametrize('hue', [345.0, 358.0, 2.0, 15.0])
def test_red_is_found_on_both_sides_of_zero_hue(hue):
    d = ColorBlobDetector(hue_min=340.0, hue_max=20.0).detect(hsv_disc(hue))
    assert d is not None
    assert abs(d.u - 200.3) < 0.2 and abs(d.v - 150.7) < 0.2


@pytest.mark.parametrize('hue', [60.0, 120.0, 240.0, 300.0])
def test_other_hues_are_not_red(hue):
    assert ColorBlobDetector(hue_min=340.0, hue_max=20.0).detect(hsv_disc(hue)) is None


def test_non_wrapping_range_finds_green_only():
    det = ColorBlobDetector(hue_min=100.0, hue_max=140.0)
    assert det.detect(hsv_disc(120.0)) is not None
    assert det.detect(hsv_disc(0.0)) is None


def test_absent_target_and_too_small_blob_give_none():
    det = ColorBlobDetector(min_area=45.0)
    background = draw_sphere((200.0, 150.0), 0.0)
    assert det.detect(background) is None
    assert det.detect(draw_sphere((200.0, 150.0), 2.5)) is None  # ~30 px < 45
    assert det.detect(draw_sphere((200.0, 150.0), 4.0)) is not None  # ~65 px


def test_largest_blob_wins_over_red_speckles():
    img = draw_sphere((250.25, 120.5), 7.0)
    img[10:12, 10:12] = (230, 10, 10)
    img[280:283, 390:393] = (230, 10, 10)
    d = ColorBlobDetector().detect(img)
    assert abs(d.u - 250.25) < 0.15 and abs(d.v - 120.5) < 0.15


def test_highlight_hole_does_not_pull_the_centroid():
    img = draw_sphere((200.0, 150.0), 10.0)
    img[144:149, 195:200] = (255, 255, 255)  # an off-centre specular spot, inside the disc
    d = ColorBlobDetector().detect(img)
    assert abs(d.u - 200.0) < 0.1 and abs(d.v - 150.0) < 0.1


def test_blob_cut_by_the_border_is_flagged():
    assert ColorBlobDetector().detect(draw_sphere((3.0, 150.0), 8.0)).touches_border
    assert not ColorBlobDetector().detect(draw_sphere((30.0, 150.0), 8.0)).touches_border


def test_detection_uv_vector():
    np.testing.assert_array_equal(Detection(1.5, 2.5, 3.0).uv, [1.5, 2.5])


def board_image(uv_centre, square_px, cols=7, rows=5, angle_deg=0.0, samples=4):
    """A printed board (cols x rows squares, one white border square) in a 400 x 300 image,
    rotated by ``angle_deg`` about its centre at ``uv_centre`` (px), supersampled."""
    a = np.radians(angle_deg)
    offsets = (np.arange(samples) + 0.5) / samples - 0.5
    v, u = np.mgrid[0:300, 0:400].astype(float)
    acc = np.zeros((300, 400))
    for du in offsets:
        for dv in offsets:
            x, y = u + du - uv_centre[0], v + dv - uv_centre[1]
            # Board coordinates in squares, origin at the board centre.
            bx = (np.cos(a) * x + np.sin(a) * y) / square_px + cols / 2.0
            by = (-np.sin(a) * x + np.cos(a) * y) / square_px + rows / 2.0
            inside = (bx >= 0) & (bx < cols) & (by >= 0) & (by < rows)
            paper = (bx >= -1) & (bx < cols + 1) & (by >= -1) & (by < rows + 1)
            black = inside & ((np.floor(bx) + np.floor(by)) % 2 == 0)
            acc += np.where(black, 20.0, np.where(paper, 245.0, 120.0))
    gray = np.round(acc / samples ** 2).astype(np.uint8)
    return np.repeat(gray[:, :, None], 3, axis=2)


@pytest.mark.parametrize('square_px, angle', [(12.0, 0.0), (8.0, 10.0), (20.0, -25.0)])
def test_checkerboard_centre_is_sub_pixel(square_px, angle):
    uv = (201.3, 148.6)
    d = CheckerboardDetector(cols=6, rows=4).detect(board_image(uv, square_px, angle_deg=angle))
    assert d is not None and d.corners.shape == (24, 2)
    assert np.hypot(d.u - uv[0], d.v - uv[1]) < 0.2


def test_checkerboard_absent_or_wrong_pattern_gives_none():
    assert CheckerboardDetector().detect(draw_sphere((200.0, 150.0), 8.0)) is None
    assert CheckerboardDetector(cols=5, rows=3).detect(board_image((200, 150), 12.0)) is None


@pytest.mark.parametrize('name, kwargs, match', [
    ('color_blob', {'hue_min': 400.0}, 'hue_min'),
    ('color_blob', {'saturation_min': 1.5}, 'saturation_min'),
    ('color_blob', {'min_area': 0.0}, 'min_area'),
    ('checkerboard', {'cols': 1}, 'cols'),
    ('checkerboard', {'subpix_window': 0}, 'subpix_window'),
    ('checkerboard', {'upscale': 9}, 'upscale'),
    ('nothing', {}, 'unknown detector'),
])
def test_bad_parameters_are_refused(name, kwargs, match):
    with pytest.raises(ValueError, match=match):
        make_detector(name, **kwargs)


def test_non_rgb_input_is_refused():
    with pytest.raises(ValueError, match='RGB uint8'):
        ColorBlobDetector().detect(np.zeros((300, 400), np.uint8))
