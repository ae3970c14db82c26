"""Synthetic world landmarks that err as MediaPipe's do (controller/sim/world_error.py)."""

from __future__ import annotations

import numpy as np

from controller.perception.camera import CameraModel
from controller.sim.synthetic_hand import SynthResult, shape_path, synthesize
from controller.sim.world_error import MEDIAPIPE_WORLD_ERROR, WorldError

CAMERA = CameraModel.from_fov(640, 480, 60.0)


def _synth(world_error: WorldError | None, seed: int = 2) -> SynthResult:
    t_s, path_m = shape_path("star", duration_s=6.0, depth_m=0.6, size_m=0.25)
    return synthesize(t_s, path_m, camera=CAMERA, noise_px=1.5, dropout=0.05, seed=seed, world_error=world_error)


def _palm_lengths(result: SynthResult) -> np.ndarray:
    worlds = [np.asarray(f.hands[0].world_m) for f in result.frames if f.hands]
    return np.array([np.linalg.norm(w[9] - w[0]) for w in worlds])


def _slow_spread(lengths: np.ndarray) -> float:
    """The palm length's spread over the frames after a 0.5 s moving average (white noise averages out)."""
    slow = np.convolve(lengths, np.ones(15) / 15, mode="valid")
    return float(np.std(slow) / np.mean(slow))


def test_that_the_world_palm_breathes_as_much_as_mediapipes_did_on_the_shared_videos() -> None:
    erring = _slow_spread(_palm_lengths(_synth(MEDIAPIPE_WORLD_ERROR)))
    exact = _slow_spread(_palm_lengths(_synth(None)))
    assert 0.025 <= erring <= 0.10, (
        erring
    )  # the shared videos: 3.0, 4.9 and 8.5 % (slow: autocorrelation at 0.4 s up to 0.8)
    assert exact < 0.01, exact  # only the 1.5 mm white noise, averaged out


def test_that_the_world_error_changes_nothing_but_the_world_landmarks() -> None:
    plain, erring = _synth(None), _synth(MEDIAPIPE_WORLD_ERROR)
    assert len(plain.frames) == len(erring.frames)
    for a, b in zip(plain.frames, erring.frames, strict=True):
        assert len(a.hands) == len(b.hands)
        for ha, hb in zip(a.hands, b.hands, strict=True):
            assert np.array_equal(ha.image, hb.image)
            assert ha.world_m is not None and hb.world_m is not None
            assert not np.allclose(ha.world_m, hb.world_m)
    assert np.array_equal(plain.truth_m, erring.truth_m)
