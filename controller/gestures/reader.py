"""From one pose per frame to held poses and commands: confidence thresholds, hold time, hysteresis.

The daemon calls ``GestureReader.update`` once per control tick with the latest HandReading (the same
frame again, or None, when nothing new arrived). The reader

- takes each new frame's pose from its reading, made once where the frame was made
  (controller/trajectory/hand_reader.py), and counts a repeated frame only once as evidence;
- makes a pose *held* only after it has been seen for ``hold_s`` at confidence >= ``min_confidence``;
  gaps shorter than ``release_s`` do not restart that count, unless another pose is seen confidently
  in ``SWITCH_FRAMES`` new frames in a row meanwhile (a fist, a palm, a fist again is two short fists,
  not one long one; a single frame of another pose is flicker);
- keeps a held pose while it is seen at confidence >= ``release_confidence`` (hysteresis), and drops
  it only when it has been missing for longer than ``release_s`` (a one-frame flicker does not drop it);
- treats a hand that has not been seen for ``lost_timeout_s`` as gone: the held pose becomes NONE;
  until then it reports the last hand it saw;
- maps the held pose to a command through the profile's ``command_map``; ``command_started`` is True
  only on the tick a command begins.
"""

from __future__ import annotations

from dataclasses import dataclass

from controller.messages import GestureReading, HandReading, Pose, PoseEstimate
from controller.profile import GesturesProfile

_EPS_S = 1e-6  # tolerance on time comparisons, so 8 ticks of 0.05 s count as the 0.4 s they are
SWITCH_FRAMES = 2  # new frames in a row of another confident pose that end the watch of the current one


@dataclass(slots=True)
class _Track:
    """A pose being watched: since when, and when it was last seen well enough."""

    pose: Pose
    since_s: float
    last_seen_s: float


class GestureReader:
    """Debounces per-frame poses into held poses and commands (see the module docstring)."""

    def __init__(self, gestures: GesturesProfile) -> None:
        self.gestures = gestures
        self._last_frame_key: tuple[str, int, float] | None = None
        self._estimate: PoseEstimate | None = None
        self._handedness: str | None = None
        self._hand_seen_s: float | None = None
        self._candidate: _Track | None = None
        self._challenger: _Track | None = None  # another confident pose seen since the candidate was
        self._challenger_frames = 0
        self._held: _Track | None = None

    @property
    def held_pose(self) -> Pose:
        return self._held.pose if self._held is not None else Pose.NONE

    def reset(self) -> None:
        """Forget everything (e.g. after the daemon changes state)."""
        self._last_frame_key = None
        self._estimate = None
        self._handedness = None
        self._hand_seen_s = None
        self._candidate = None
        self._challenger = None
        self._challenger_frames = 0
        self._held = None

    def update(self, t_s: float, reading: HandReading | None) -> GestureReading:
        """One tick: take the frame's pose if it is new, advance the timing, return the verdict."""
        fresh = self._observe(t_s, reading)
        lost = self._hand_seen_s is None or t_s - self._hand_seen_s > self.gestures.lost_timeout_s + _EPS_S
        if lost:
            self._estimate = None
            self._handedness = None
        before = Pose.NONE if self._held is None else self._held.pose  # ``held_pose``, read without its call
        self._advance(t_s, self._estimate if fresh else None, lost)
        held = Pose.NONE if self._held is None else self._held.pose
        command = self.gestures.command_map.get(held)
        started = command is not None and held != before
        estimate = self._estimate
        if estimate is None:
            return GestureReading(t_s=t_s, held_pose=held, command=command, command_started=started)
        return GestureReading(
            t_s=t_s,
            pose=estimate.pose,
            confidence=estimate.confidence,
            fingers=estimate.fingers,
            center_norm=estimate.center_norm,
            handedness=self._handedness,
            held_pose=held,
            command=command,
            command_started=started,
        )

    def _observe(self, t_s: float, reading: HandReading | None) -> bool:
        """Take the reading's pose if its frame is new; True when this tick brought a new hand estimate."""
        if reading is None:
            return False
        frame = reading.frame
        key = (frame.source, frame.frame_index, frame.t_s)
        if key == self._last_frame_key:
            return False
        self._last_frame_key = key
        hand = frame.hand
        if reading.pose is None or hand is None:
            return False
        self._estimate = reading.pose
        self._handedness = hand.handedness
        self._hand_seen_s = t_s
        return True

    def _advance(self, t_s: float, estimate: PoseEstimate | None, lost: bool) -> None:
        g = self.gestures
        if lost:
            self._held = None
            self._candidate = None
            return
        if estimate is not None:
            pose, confidence = estimate.pose, estimate.confidence
            if self._held is not None and pose == self._held.pose and confidence >= g.release_confidence:
                self._held.last_seen_s = t_s
            if pose != Pose.NONE and confidence >= g.min_confidence:
                if self._candidate is not None and self._candidate.pose == pose:
                    self._candidate.last_seen_s = t_s
                    self._challenger, self._challenger_frames = None, 0
                elif self._candidate is None or t_s - self._candidate.last_seen_s > g.release_s + _EPS_S:
                    self._candidate = _Track(pose, t_s, t_s)
                    self._challenger, self._challenger_frames = None, 0
                else:  # another pose while the candidate is briefly unseen: flicker, or the hand changed
                    if self._challenger is None or self._challenger.pose != pose:
                        self._challenger, self._challenger_frames = _Track(pose, t_s, t_s), 0
                    self._challenger.last_seen_s = t_s
                    self._challenger_frames += 1
                    if self._challenger_frames >= SWITCH_FRAMES:
                        self._candidate, self._challenger, self._challenger_frames = self._challenger, None, 0
            else:
                self._challenger, self._challenger_frames = None, 0
        if self._held is not None and t_s - self._held.last_seen_s > g.release_s + _EPS_S:
            self._held = None
        if self._candidate is not None and t_s - self._candidate.last_seen_s > g.release_s + _EPS_S:
            self._candidate = None
        candidate = self._candidate
        if (
            candidate is not None
            and (self._held is None or self._held.pose != candidate.pose)
            and t_s - candidate.since_s >= g.hold_s - _EPS_S
            and candidate.last_seen_s == t_s
        ):
            self._held = _Track(candidate.pose, candidate.since_s, t_s)
