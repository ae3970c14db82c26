"""The view a still is read again in (classify --augment): built from the hand, and mapped back exactly."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.messages import HandObservation, frozen_array
from controller.perception.rereads import ASPECT_SQUEEZE, CROP_PX, CROP_SIDE, mapped_back, wide_transform

WIDTH_PX, HEIGHT_PX = 640, 480


def _hand(seed: int) -> HandObservation:
    rng = np.random.default_rng(seed)
    image = np.column_stack((rng.uniform(0.3, 0.6, 21), rng.uniform(0.2, 0.7, 21), rng.normal(0.0, 0.05, 21)))
    return HandObservation("Right", 0.9, frozen_array(image), frozen_array(rng.normal(0.0, 0.05, (21, 3))))


def _as_seen_in_wide(hand: HandObservation) -> tuple[HandObservation, np.ndarray]:
    """The hand as MediaPipe would report it in the view's image (normalised to the view), and its view pixels."""
    transform = wide_transform(hand, WIDTH_PX, HEIGHT_PX)
    view_px = np.asarray(hand.image)[:, :2] * (WIDTH_PX, HEIGHT_PX) @ transform.matrix[:, :2].T + transform.matrix[:, 2]
    width, height = transform.size_px
    z = np.asarray(hand.image)[:, 2] * WIDTH_PX * transform.scale / width
    world = np.array(hand.world_m)  # the view squeezes the hand along y, and MediaPipe's 3-D hand with it
    world[:, :2] = world[:, :2] @ np.diag((1.0, ASPECT_SQUEEZE)).T / math.sqrt(ASPECT_SQUEEZE)
    seen = HandObservation(
        "Right", 0.9, frozen_array(np.column_stack((view_px / (width, height), z))), frozen_array(world)
    )
    return seen, view_px


def test_that_a_hand_read_in_the_wide_view_maps_back_to_where_it_is() -> None:
    for seed in range(5):
        hand = _hand(seed)
        seen, _ = _as_seen_in_wide(hand)
        back = mapped_back(seen, wide_transform(hand, WIDTH_PX, HEIGHT_PX), WIDTH_PX, HEIGHT_PX)
        np.testing.assert_allclose(back.image, hand.image, atol=1e-9)
        assert back.world_m is not None and hand.world_m is not None
        np.testing.assert_allclose(back.world_m, hand.world_m, atol=1e-9)


def test_that_wide_frames_the_hand_and_squeezes_it_to_three_quarters_of_its_height() -> None:
    for seed in range(5):
        hand = _hand(seed)
        original_px = np.asarray(hand.image)[:, :2] * (WIDTH_PX, HEIGHT_PX)
        scale = CROP_PX / (CROP_SIDE * max(np.ptp(original_px, axis=0)))  # the hand fills 1 / CROP_SIDE of the view
        _, wide_px = _as_seen_in_wide(hand)
        assert np.ptp(wide_px[:, 0]) == pytest.approx(scale * np.ptp(original_px[:, 0]))
        assert np.ptp(wide_px[:, 1]) == pytest.approx(ASPECT_SQUEEZE * scale * np.ptp(original_px[:, 1]))
        assert np.allclose((wide_px.min(axis=0) + wide_px.max(axis=0)) / 2, CROP_PX / 2)  # centred
