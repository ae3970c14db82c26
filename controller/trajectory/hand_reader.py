"""The hand-reading stage: each frame's first hand read once, into its pose and its palm's metric pose.

Both depend only on the frame, the camera that saw it, the profile and the user's open hand learned
from the frames before it (controller/trajectory/palm_shape.py), so the stage runs where frames are
made, in frame order: in the perception worker for a live source (its own process and core, off the 20 Hz loop),
at the loading of a recording for a replay. Every feed hands the loop ``HandReading`` values made here;
nothing downstream classifies a pose or solves PnP again (docs/architecture.md says why it runs there).
"""

from __future__ import annotations

from typing import Any

from controller.gestures.model import load_recognizer
from controller.gestures.poses import PoseRecognizer
from controller.messages import HandFrame, HandReading, Pose
from controller.perception.camera import CameraModel
from controller.profile import Profile
from controller.trajectory.handpose import estimate_hand_pose
from controller.trajectory.palm_shape import OpenHandEstimator


class HandReader:
    """``reader(frame, camera)``: the frame's ``HandReading`` (pose and palm pose None without a hand).

    Picklable, so a live feed can hand it to its worker process: the profile's recogniser is loaded on
    first use, in whichever process does the work; a ``recognizer`` given here (a benchmark comparing
    recognisers) travels with the reader instead.
    """

    def __init__(self, profile: Profile, recognizer: PoseRecognizer | None = None) -> None:
        self.gestures = profile.gestures
        self.hand_size_scale = profile.trajectory.hand_size_scale
        self._given = recognizer
        self._recognizer = recognizer
        self._open_hand = OpenHandEstimator()  # the user's open hand, learned from the frames read so far

    def __getstate__(self) -> dict[str, Any]:
        return {"gestures": self.gestures, "hand_size_scale": self.hand_size_scale, "given": self._given}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.gestures = state["gestures"]
        self.hand_size_scale = state["hand_size_scale"]
        self._given = self._recognizer = state["given"]
        self._open_hand = OpenHandEstimator()

    @property
    def recognizer(self) -> PoseRecognizer:
        if self._recognizer is None:
            self._recognizer = load_recognizer(self.gestures)
        return self._recognizer

    def __call__(self, frame: HandFrame, camera: CameraModel) -> HandReading:
        hand = frame.hand
        if hand is None:
            return HandReading(frame)
        pose = self.recognizer.classify(hand, frame.width_px, frame.height_px)
        self._open_hand.update(hand, pose.pose is Pose.OPEN_PALM)
        palm = estimate_hand_pose(hand, camera, frame.t_s, self.hand_size_scale, self._open_hand.object_for(hand))
        return HandReading(frame, pose, palm)
