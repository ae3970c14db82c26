"""The landmark Kalman filter: less jitter on a still hand, tracking of a moving one, gating, misses."""

from __future__ import annotations

import dataclasses

import numpy as np

from controller.messages import HandFrame, HandObservation, frozen_array
from controller.perception.filter import LandmarkFilter
from controller.profile import LandmarkFilterProfile

WIDTH_PX, HEIGHT_PX = 640, 480
FPS = 30.0


def _hand_shape() -> np.ndarray:
    """21 landmarks spread like a hand about 120 px across, in pixels, centred on the origin."""
    angles = np.linspace(-0.9, 0.9, 21)
    radii = np.linspace(20.0, 120.0, 21)
    return np.column_stack([radii * np.sin(angles), -radii * np.cos(angles), np.zeros(21)])


def _frame(t_s: float, index: int, centre_px: np.ndarray | None, noise_px: np.ndarray | None = None) -> HandFrame:
    if centre_px is None:
        return HandFrame(t_s=t_s, frame_index=index, width_px=WIDTH_PX, height_px=HEIGHT_PX)
    points_px = _hand_shape() + np.r_[centre_px, 0.0]
    if noise_px is not None:
        points_px = points_px + noise_px
    image = points_px / np.array([WIDTH_PX, HEIGHT_PX, WIDTH_PX])
    world = frozen_array(np.zeros((21, 3)))
    hand = HandObservation(handedness="Right", score=0.9, image=frozen_array(image), world_m=world)
    return HandFrame(t_s=t_s, frame_index=index, width_px=WIDTH_PX, height_px=HEIGHT_PX, hands=(hand,))


def _px(frame: HandFrame) -> np.ndarray:
    assert frame.hand is not None
    scaled: np.ndarray = np.asarray(frame.hand.image[:, :2], dtype=np.float64) * np.array([WIDTH_PX, HEIGHT_PX])
    return scaled


def test_that_a_still_hand_jitters_less_after_the_filter() -> None:
    rng = np.random.default_rng(1)
    landmark_filter = LandmarkFilter(LandmarkFilterProfile())
    centre = np.array([320.0, 300.0])
    raw, filtered = [], []
    for index in range(90):
        frame = _frame(index / FPS, index, centre, rng.normal(0.0, 2.0, size=(21, 3)))
        raw.append(_px(frame))
        filtered.append(_px(landmark_filter.step(frame)))

    def jitter(series: list[np.ndarray]) -> float:
        return float(np.sqrt((np.diff(np.array(series[30:]), axis=0) ** 2).sum(axis=2).mean()))

    assert jitter(filtered) < 0.7 * jitter(raw)


def test_that_a_hand_moving_at_constant_speed_is_followed_without_lag() -> None:
    landmark_filter = LandmarkFilter(LandmarkFilterProfile())
    velocity_px_per_s = np.array([300.0, -120.0])
    errors = []
    for index in range(60):
        centre = np.array([100.0, 400.0]) + velocity_px_per_s * index / FPS
        out = landmark_filter.step(_frame(index / FPS, index, centre))
        errors.append(float(np.abs(_px(out) - (_hand_shape()[:, :2] + centre)).max()))
    assert max(errors[20:]) < 0.5  # after settling, well under a pixel behind


def test_that_a_one_frame_jump_is_gated_and_a_lasting_one_restarts_the_track() -> None:
    settings = LandmarkFilterProfile(gate_reset_frames=2)
    landmark_filter = LandmarkFilter(settings)
    home, away = np.array([200.0, 240.0]), np.array([520.0, 240.0])
    for index in range(10):
        landmark_filter.step(_frame(index / FPS, index, home))
    glitch = landmark_filter.step(_frame(10 / FPS, 10, away))
    assert np.abs(_px(glitch).mean(axis=0) - (_hand_shape()[:, :2].mean(axis=0) + home)).max() < 1.0
    assert landmark_filter.stats.gated == 1
    lasting = landmark_filter.step(_frame(11 / FPS, 11, away))
    assert np.abs(_px(lasting).mean(axis=0) - (_hand_shape()[:, :2].mean(axis=0) + away)).max() < 1.0
    assert landmark_filter.stats.tracks_started == 2


def test_that_a_short_miss_is_predicted_and_a_long_one_drops_the_track() -> None:
    settings = LandmarkFilterProfile(max_prediction_s=0.2, drop_after_s=0.5)
    landmark_filter = LandmarkFilter(settings)
    velocity_px_per_s = np.array([150.0, 0.0])
    for index in range(30):
        landmark_filter.step(_frame(index / FPS, index, np.array([100.0, 200.0]) + velocity_px_per_s * index / FPS))
    last_t_s = 29 / FPS
    predicted = landmark_filter.step(_frame(last_t_s + 0.1, 30, None))
    expected = np.array([100.0, 200.0]) + velocity_px_per_s * (last_t_s + 0.1)
    assert predicted.hand is not None
    assert np.abs(_px(predicted).mean(axis=0) - (_hand_shape()[:, :2].mean(axis=0) + expected)).max() < 2.0
    assert landmark_filter.step(_frame(last_t_s + 0.3, 31, None)).hands == ()
    assert landmark_filter.tracking
    assert landmark_filter.step(_frame(last_t_s + 0.6, 32, None)).hands == ()
    assert not landmark_filter.tracking
    fresh = landmark_filter.step(_frame(last_t_s + 0.7, 33, np.array([400.0, 100.0])))
    assert np.abs(_px(fresh) - (_hand_shape()[:, :2] + [400.0, 100.0])).max() < 1e-6
    assert landmark_filter.stats.tracks_started == 2 and landmark_filter.stats.tracks_dropped == 1


def test_that_a_gated_hand_past_the_prediction_never_promotes_another_hand_to_the_followed_one() -> None:
    """num_hands >= 2: the nearest hand gated 0.3 s after the last measurement (past max_prediction_s 0.2, before
    drop_after_s 0.5) left the other, farther hand as hands[0], the followed one, never matched to the track (R2's
    F10). Now that frame has no hand; the gate's reset starts a track on the nearest. Test fails before."""
    settings = LandmarkFilterProfile(max_prediction_s=0.2, drop_after_s=0.5, gate_reset_frames=2)
    landmark_filter = LandmarkFilter(settings)
    home = np.array([350.0, 240.0])
    for index in range(10):
        landmark_filter.step(_frame(index / FPS, index, home))
    near, far = (_frame(0.0, 0, home + np.array([dx, 0.0])).hands[0] for dx in (-220.0, 290.0))
    two = HandFrame(t_s=9 / FPS + 0.3, frame_index=19, width_px=WIDTH_PX, height_px=HEIGHT_PX, hands=(far, near))
    assert landmark_filter.step(two).hands == ()
    assert landmark_filter.stats.gated == 1 and landmark_filter.tracking
    again = landmark_filter.step(dataclasses.replace(two, t_s=two.t_s + 1 / FPS, frame_index=20))
    assert np.abs(_px(again).mean(axis=0) - (_hand_shape()[:, :2].mean(axis=0) + home - [220.0, 0.0])).max() < 1.0
    assert landmark_filter.stats.tracks_started == 2  # the nearest, once the gate gave up on the old track


def test_that_a_disabled_filter_passes_frames_through() -> None:
    landmark_filter = LandmarkFilter(LandmarkFilterProfile(enabled=False))
    frame = _frame(0.0, 0, np.array([10.0, 10.0]))
    assert landmark_filter.step(frame) is frame


def test_that_the_filter_keeps_frame_fields_and_the_measured_hand_details() -> None:
    landmark_filter = LandmarkFilter(LandmarkFilterProfile())
    frame = _frame(1.25, 37, np.array([300.0, 200.0]))
    out = landmark_filter.step(frame)
    assert (out.t_s, out.frame_index, out.width_px, out.height_px) == (1.25, 37, WIDTH_PX, HEIGHT_PX)
    assert out.hand is not None and frame.hand is not None
    assert out.hand.handedness == "Right" and out.hand.score == 0.9 and out.hand.world_m is frame.hand.world_m
    assert not out.hand.image.flags.writeable


def test_that_the_vectorised_filter_matches_filterpy_coordinate_by_coordinate() -> None:
    from filterpy.common import Q_discrete_white_noise
    from filterpy.kalman import KalmanFilter

    settings = LandmarkFilterProfile()
    rng = np.random.default_rng(7)
    times_s = np.cumsum(rng.uniform(0.025, 0.045, size=40))
    centres = np.c_[200.0 + 250.0 * times_s, 300.0 - 90.0 * times_s**2]
    frames = [_frame(float(t), i, centres[i], rng.normal(0.0, 2.0, size=(21, 3))) for i, t in enumerate(times_s)]
    landmark_filter = LandmarkFilter(settings)
    ours = [_px(landmark_filter.step(frame)) for frame in frames]

    measured = [float(_px(frame)[5, 0]) for frame in frames]  # landmark 5, x
    reference = KalmanFilter(dim_x=2, dim_z=1)
    reference.x = np.array([[measured[0]], [0.0]])
    reference.P = np.diag([settings.measurement_noise_px**2, 1000.0**2])
    reference.H = np.array([[1.0, 0.0]])
    reference.R = np.array([[settings.measurement_noise_px**2]])
    theirs = [measured[0]]
    for previous_s, t_s, z in zip(times_s[:-1], times_s[1:], measured[1:], strict=True):
        dt_s = float(t_s - previous_s)
        reference.F = np.array([[1.0, dt_s], [0.0, 1.0]])
        reference.Q = Q_discrete_white_noise(dim=2, dt=dt_s, var=settings.process_noise_px_per_s2**2)
        reference.predict()
        reference.update(np.array([[z]]))
        theirs.append(float(reference.x[0, 0]))
    assert np.allclose([o[5, 0] for o in ours], theirs, rtol=0, atol=1e-6)
