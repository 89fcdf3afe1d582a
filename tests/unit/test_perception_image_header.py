"""An Image message ruled out from its header alone: too large to decode, or inconsistent."""

from stereo_perception.pipeline import (BAD_IMAGE, DEFAULT_MAX_IMAGE_PIXELS,
                                        image_header_problem, IMAGE_TOO_LARGE)
import pytest


def check(width, height, step, encoding='rgb8', data_length=None, max_pixels=120_000):
    length = step * height if data_length is None else data_length
    return image_header_problem('left', width, height, step, encoding, length, max_pixels)


def test_an_image_up_to_the_limit_passes_in_every_encoding():
    for encoding, channels in (('rgb8', 3), ('bgr8', 3), ('rgba8', 4), ('bgra8', 4),
                               ('mono8', 1)):
        assert check(400, 300, 400 * channels, encoding) == (None, '')
    assert check(400, 300, 1280) == (None, '')                   # padded rows
    assert check(400, 300, 400, 'yuv422') == (None, '')          # left to the encoding check


@pytest.mark.parametrize('width, height', [(400, 301), (10000, 10000), (120_001, 1)])
def test_more_pixels_than_the_limit_are_refused_naming_size_and_limit(width, height):
    # The header alone decides: a 10000 x 10000 header with no data behind it is refused
    # as too large before its (wrong) data length is looked at.
    reason, message = check(width, height, 3 * width, data_length=10)
    assert reason == IMAGE_TOO_LARGE
    assert f'{width} x {height} px' in message and 'max_image_pixels 120000 px' in message


def test_more_data_than_the_limit_allows_is_refused_even_with_a_small_size():
    # 10 x 10 px claimed, but a step of 100,000 bytes: 1 MB of rows nobody needs.
    reason, message = check(10, 10, 100_000)
    assert reason == IMAGE_TOO_LARGE and '1000000 bytes' in message
    assert check(10, 10, 48_000)[0] is None                      # 480,000 B = 4 B x 120,000 px


@pytest.mark.parametrize('width, height, step, encoding, length, words', [
    (0, 300, 1200, 'rgb8', 0, 'empty'),
    (400, 0, 1200, 'rgb8', 0, 'empty'),
    (400, 300, 1200, 'bgra8', 360_000, 'step 1200 bytes too small'),
    (400, 300, 1199, 'rgb8', 359_700, 'step 1199 bytes too small'),
    (400, 300, 1200, 'rgb8', 359_999, 'data length 359999 bytes != step 1200 x height 300'),
    (400, 300, 1200, 'rgb8', 0, 'data length 0 bytes'),
])
def test_a_header_its_data_does_not_match_is_refused(width, height, step, encoding, length,
                                                     words):
    reason, message = check(width, height, step, encoding, data_length=length)
    assert reason == BAD_IMAGE and words in message


def test_the_default_limit_is_4096_by_3072():
    assert DEFAULT_MAX_IMAGE_PIXELS == 4096 * 3072
    assert check(4096, 3072, 3 * 4096, max_pixels=DEFAULT_MAX_IMAGE_PIXELS) == (None, '')
    assert check(4096, 3073, 3 * 4096, max_pixels=DEFAULT_MAX_IMAGE_PIXELS)[0] == IMAGE_TOO_LARGE
