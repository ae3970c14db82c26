"""The views a still is read again in (classify --augment): built from the hand, and mapped back exactly."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.messages import HandObservation, frozen_array
from controller.perception.rereads import (
    ASPECT_SQUEEZE,
    CROP_PX,
    CROP_SIDE,
    MIDDLE_MCP,
    VIEWS,
    WRIST,
    View,
    mapped_back,
    view_transform,
)

WIDTH_PX, HEIGHT_PX = 640, 480


def _hand(seed: int) -> HandObservation:
    rng = np.random.default_rng(seed)
    image = np.column_stack((rng.uniform(0.3, 0.6, 21), rng.uniform(0.2, 0.7, 21), rng.normal(0.0, 0.05, 21)))
    return HandObservation("Right", 0.9, frozen_array(image), frozen_array(rng.normal(0.0, 0.05, (21, 3))))


def _as_seen_in(hand: HandObservation, view: View) -> tuple[HandObservation, np.ndarray]:
    """The hand as MediaPipe would report it in the view's image (normalised to the view), and its view pixels."""
    transform = view_transform(view, hand, WIDTH_PX, HEIGHT_PX)
    view_px = np.asarray(hand.image)[:, :2] * (WIDTH_PX, HEIGHT_PX) @ transform.matrix[:, :2].T + transform.matrix[:, 2]
    width, height = transform.size_px
    z = np.asarray(hand.image)[:, 2] * WIDTH_PX * transform.scale / width
    angle = transform.angle_rad
    world = np.array(hand.world_m)
    turn = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    if view == "wide":  # the view squeezes the hand along y: so does the world reading of it
        turn = np.diag((1.0, ASPECT_SQUEEZE)) @ turn / math.sqrt(ASPECT_SQUEEZE)
    world[:, :2] = world[:, :2] @ turn.T
    seen = HandObservation(
        "Right", 0.9, frozen_array(np.column_stack((view_px / (width, height), z))), frozen_array(world)
    )
    return seen, view_px


@pytest.mark.parametrize("view", VIEWS)
def test_that_a_hand_read_in_a_view_maps_back_to_where_it_is(view: View) -> None:
    for seed in range(5):
        hand = _hand(seed)
        seen, _ = _as_seen_in(hand, view)
        back = mapped_back(seen, view_transform(view, hand, WIDTH_PX, HEIGHT_PX), WIDTH_PX, HEIGHT_PX)
        np.testing.assert_allclose(back.image, hand.image, atol=1e-9)
        np.testing.assert_allclose(back.world_m, hand.world_m, atol=1e-9)


def test_that_upright_turns_the_wrist_to_knuckle_axis_up_and_crop_frames_the_hand() -> None:
    for seed in range(5):
        hand = _hand(seed)
        _, upright_px = _as_seen_in(hand, "upright")
        axis = upright_px[MIDDLE_MCP] - upright_px[WRIST]
        assert abs(axis[0]) < 1e-9 and axis[1] < 0.0  # image y grows downwards: up is -y
        _, crop_px = _as_seen_in(hand, "crop")
        extent = np.ptp(crop_px, axis=0)
        assert max(extent) == pytest.approx(CROP_PX / CROP_SIDE)  # the hand fills 1 / CROP_SIDE of the crop
        assert np.allclose((crop_px.min(axis=0) + crop_px.max(axis=0)) / 2, CROP_PX / 2)  # centred


def test_that_wide_squeezes_the_hand_to_three_quarters_of_its_height_and_frames_it() -> None:
    for seed in range(5):
        hand = _hand(seed)
        _, crop_px = _as_seen_in(hand, "crop")
        _, wide_px = _as_seen_in(hand, "wide")
        assert np.ptp(wide_px[:, 0]) == pytest.approx(np.ptp(crop_px[:, 0]))
        assert np.ptp(wide_px[:, 1]) == pytest.approx(ASPECT_SQUEEZE * np.ptp(crop_px[:, 1]))
        assert np.allclose((wide_px.min(axis=0) + wide_px.max(axis=0)) / 2, CROP_PX / 2)  # centred
