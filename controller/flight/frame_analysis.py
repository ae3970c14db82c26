"""The loop's per-frame work done where frames are made: the first hand's pose and its palm's PnP pose.

Both depend only on the frame, the camera that saw it and the profile, so the perception worker
(live sources, in its own process) or the replay's loading (recordings) does them once per frame and
the 20 Hz loop only reads ``HandFrame.analysis`` (docs/realtime.md). The loop does the same work
itself for a frame that arrives without it, with the same functions, so the result is identical.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from controller.gestures.model import load_recognizer
from controller.gestures.poses import PoseRecognizer
from controller.messages import FrameAnalysis, HandFrame
from controller.perception.camera import CameraModel
from controller.profile import Profile
from controller.trajectory.handpose import estimate_hand_pose


class FrameAnalyser:
    """``analyser(frame, camera)``: the frame with its ``analysis`` filled in (unchanged without a hand).

    Picklable: the recogniser is loaded on first use, in whichever process does the work.
    """

    def __init__(self, profile: Profile) -> None:
        self.gestures = profile.gestures
        self.hand_size_scale = profile.trajectory.hand_size_scale
        self._recognizer: PoseRecognizer | None = None

    def __getstate__(self) -> dict[str, Any]:
        return {"gestures": self.gestures, "hand_size_scale": self.hand_size_scale}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.gestures = state["gestures"]
        self.hand_size_scale = state["hand_size_scale"]
        self._recognizer = None

    @property
    def recognizer(self) -> PoseRecognizer:
        if self._recognizer is None:
            self._recognizer = load_recognizer(self.gestures)
        return self._recognizer

    def __call__(self, frame: HandFrame, camera: CameraModel) -> HandFrame:
        hand = frame.hand
        if hand is None:
            return frame
        pose = self.recognizer.classify(hand, frame.width_px, frame.height_px)
        palm = estimate_hand_pose(hand, camera, frame.t_s, hand_size_scale=self.hand_size_scale)
        return dataclasses.replace(frame, analysis=FrameAnalysis(pose=pose, palm=palm))
