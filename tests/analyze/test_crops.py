"""Cutting all crops of a frame at once: clipping, skip reasons, the crop ↔ image mapping, pyramid sampling."""

import cv2
import numpy as np
import pytest

from detta_studio.analyze.crops import clip_boxes, extract_crops, head_and_shoulders, head_square, padded_square


def _image(height=120, width=160):
    y, x = np.mgrid[0:height, 0:width]
    return np.stack([x % 256, y % 256, (x + y) % 256], axis=2).astype(np.uint8)


def test_crops_hold_the_region_and_map_back_to_the_image():
    image = _image()
    regions = np.array([[10.0, 20.0, 40.0, 40.0], [100.0, 50.0, 20.0, 40.0]])
    batch = extract_crops(image, regions, (40, 40))
    assert batch.crops.shape == (2, 40, 40, 3)
    assert batch.rows.tolist() == [0, 1] and batch.skipped == {}
    # A 1:1 crop reproduces the pixels exactly (channel 0 is x, channel 1 is y).
    assert np.array_equal(batch.crops[0], image[20:60, 10:50])
    # The second region is stretched to 2x in width: crop pixel centres map back onto the region.
    points = np.array([[[0.0, 0.0], [40.0, 40.0], [20.0, 10.0]]] * 2)
    back = batch.to_image(points)
    assert np.allclose(back[1], [[100, 50], [120, 90], [110, 60]])
    assert abs(int(batch.crops[1, 10, 20, 0]) - 110) <= 1  # x at crop column 20 ≈ 100 + 20.5 / 2


def test_regions_outside_too_small_or_not_finite_are_skipped_with_a_reason():
    image = _image()
    regions = np.array([
        [-20.0, -20.0, 50.0, 50.0],   # partly outside: clipped to 30x30
        [500.0, 10.0, 30.0, 30.0],    # outside
        [10.0, 10.0, 3.0, 30.0],      # too small
        [np.nan, 10.0, 30.0, 30.0],   # not finite
        [10.0, 10.0, 0.0, 30.0],      # empty
        [150.0, 100.0, 40.0, 40.0],   # 10x20 inside: too small for 12 px
    ])
    batch = extract_crops(image, regions, (16, 16), min_side_px=12)
    assert batch.rows.tolist() == [0]
    assert np.allclose(batch.origin_px[0], [0, 0]) and np.allclose(batch.scale[0], [30 / 16, 30 / 16])
    assert batch.skipped[1] == "outside the image"
    assert batch.skipped[2].startswith("too small")
    assert batch.skipped[3].startswith("invalid box") and batch.skipped[4].startswith("invalid box")
    assert batch.skipped[5].startswith("too small (10x20 px")


def test_unclipped_regions_are_padded_with_black():
    image = np.full((50, 50, 3), 200, np.uint8)
    batch = extract_crops(image, np.array([[-50.0, 0.0, 100.0, 50.0]]), (10, 20), clip=False)
    assert batch.crops[0, :, :9].max() == 0 and batch.crops[0, :, 11:].min() == 200


def test_large_regions_are_sampled_from_the_pyramid_without_aliasing():
    # A fine checkerboard averaged by an 8x downscale must come out grey, not as moiré.
    image = np.indices((400, 400)).sum(axis=0) % 2 * 255
    image = np.repeat(image[..., None], 3, axis=2).astype(np.uint8)
    batch = extract_crops(image, np.array([[0.0, 0.0, 400.0, 400.0]]), (50, 50))
    reference = cv2.resize(image, (50, 50), interpolation=cv2.INTER_AREA)
    assert np.abs(batch.crops[0].astype(int) - reference.astype(int))[5:-5, 5:-5].max() < 20


def test_region_helpers_follow_the_box():
    boxes = np.array([[100.0, 50.0, 40.0, 100.0]])
    assert np.allclose(head_square(boxes), [[120 - 11, 57.5 - 11, 22, 22]])
    assert np.allclose(head_and_shoulders(boxes), [[120 - 21, 49, 42, 25.2]])
    assert np.allclose(padded_square(boxes, 0.3), [[120 - 65, 100 - 65, 130, 130]])
    assert np.allclose(clip_boxes(np.array([[-10.0, 5.0, 30.0, 200.0]]), 160, 120), [[0, 5, 20, 115]])


@pytest.mark.parametrize("count", [0, 1, 300])
def test_many_or_no_crops(count):
    image = _image()
    regions = np.tile([[10.0, 10.0, 60.0, 60.0]], (count, 1))
    batch = extract_crops(image, regions, (128, 128))
    assert batch.crops.shape == (count, 128, 128, 3)
    if count:
        assert np.array_equal(batch.crops[0], batch.crops[-1])


def test_black_outside_keeps_only_the_grown_box():
    from detta_studio.analyze.crops import black_outside

    image = np.full((100, 100, 3), 255, np.uint8)
    boxes = np.array([[40.0, 20.0, 20.0, 60.0]])
    batch = extract_crops(image, padded_square(boxes, 0.5), (90, 90), clip=False)  # 90 px square from (5, 5)
    masked = black_outside(batch, boxes, margin=0.25)  # box grown to x 35..65, y 5..95
    # Crop column c is image x 5 + c .. 6 + c: columns 30..59 (x 35..65) are kept.
    assert masked[0, 45, 29].max() == 0 and masked[0, 45, 30].min() == 255
    assert masked[0, 45, 59].min() == 255 and masked[0, 45, 60].max() == 0
    assert masked[0, 0, 45].min() == 255 and masked[0, 89, 45].min() == 255  # y 5..95 spans the whole crop
