"""MediaPipe's Tasks API HandLandmarker, wrapped to turn BGR images into HandFrames.

Handedness: on unmirrored images the Tasks API already reports the person's own hand (checked on
MediaPipe's sample photos: the right hand in thumbs-up.png is "Right", the left hand in
hand_thumb_up.jpg is "Left"), which is what messages.HandObservation wants, so labels pass through.

Mirror ensemble (IMAGE mode, ``perception.image_mirror_ensemble``): every pass also runs on the
mirrored image; when both views see the same hand, the one MediaPipe is surer of (handedness
confidence) is kept. The landmark model is not mirror-symmetric, and on a few photos one view draws a
raised finger curled; docs/perception.md gives what it buys.
"""

from __future__ import annotations

from types import TracebackType
from typing import Any, Literal

import numpy as np

from controller.errors import HandpilotError
from controller.messages import LANDMARK_COUNT, HandFrame, HandObservation, frozen_array
from controller.perception.model import model_origin, resolve_model_path, unloadable_model_hint
from controller.profile import PerceptionProfile

RunMode = Literal["image", "video"]
# A larger image is read downscaled to this longer side (INTER_AREA): MediaPipe reads palms at 192 px and hands at
# 224 px, so the landmarks move by about 0.001 of the image (a 7680x6252 photo: 0.0010), while each pass over a
# 12000x12000 photo copied it four times over (3.9 GB and 20 s for one image, now 4096 px: a fraction of both).
MAX_SIDE_PX = 4096


def _observations(result: Any) -> list[HandObservation]:
    """MediaPipe's result as HandObservations, in MediaPipe's order."""
    hands = []
    for number, landmarks in enumerate(result.hand_landmarks):
        if len(landmarks) != LANDMARK_COUNT:
            continue
        category = result.handedness[number][0]
        world = result.hand_world_landmarks[number] if number < len(result.hand_world_landmarks) else None
        hands.append(
            HandObservation(
                handedness=str(category.category_name),
                score=float(category.score),
                image=frozen_array([[p.x, p.y, p.z] for p in landmarks]),
                world_m=None if world is None else frozen_array([[p.x, p.y, p.z] for p in world]),
            )
        )
    return hands


def _mirrored(hand: HandObservation) -> HandObservation:
    """A hand seen in a mirrored image, mapped back to the original image (x and handedness flipped)."""
    image = np.array(hand.image)
    image[:, 0] = 1.0 - image[:, 0]
    world = None
    if hand.world_m is not None:
        world = np.array(hand.world_m)
        world[:, 0] = -world[:, 0]
    handedness = {"Left": "Right", "Right": "Left"}.get(hand.handedness, hand.handedness)
    return HandObservation(handedness, hand.score, frozen_array(image), None if world is None else frozen_array(world))


def _center_inside(hand: HandObservation, other: HandObservation) -> bool:
    """Whether the centre of ``hand``'s landmarks lies in the box of ``other``'s (image x, y)."""
    center = hand.image[:, :2].mean(axis=0)
    return bool(np.all(other.image[:, :2].min(axis=0) <= center) and np.all(center <= other.image[:, :2].max(axis=0)))


def merge_mirror_views(direct: list[HandObservation], mirrored: list[HandObservation]) -> list[HandObservation]:
    """The hands of an image and of its mirror (already mapped back), one per hand.

    A direct hand and a mirrored one are the same hand when each one's landmark centre lies in the
    other's landmark box; of the two, the higher handedness confidence wins (ties: the direct view),
    a criterion that needs no labels. Mirrored hands with no direct twin count only when the direct
    view found nothing (as the ``flip`` retry does), so the mirror never adds a hand beside one found.
    """
    if not direct:
        return list(mirrored)
    merged = []
    unused = list(mirrored)
    for hand in direct:
        twin = next((m for m in unused if _center_inside(hand, m) and _center_inside(m, hand)), None)
        if twin is not None:
            unused.remove(twin)
            hand = twin if twin.score > hand.score else hand
        merged.append(hand)
    return merged


def _unpadded(hand: HandObservation, border_px: int, width_px: int, height_px: int) -> HandObservation:
    """A hand found in the image padded by ``border_px`` per side, in the original image's coordinates."""
    image = np.array(hand.image)
    padded_w, padded_h = width_px + 2 * border_px, height_px + 2 * border_px
    image[:, 0] = (image[:, 0] * padded_w - border_px) / width_px
    image[:, 1] = (image[:, 1] * padded_h - border_px) / height_px
    image[:, 2] = image[:, 2] * padded_w / width_px  # MediaPipe's z has the scale of x
    return HandObservation(hand.handedness, hand.score, frozen_array(image), hand.world_m)


class Landmarker:
    """Hand landmarks for one image at a time; a context manager that closes MediaPipe's landmarker.

    ``mode="video"`` tracks the hand from frame to frame (cheaper, steadier; frames must come with
    increasing ``t_s``); ``mode="image"`` runs the palm detector on every image, and with the profile's
    ``image_mirror_ensemble`` every pass on the mirrored image too (twice the cost; video mode never).
    A frame where nothing is found is tried again with the profile's ``retry_passes`` (always in image
    mode, in video mode only with ``retry_in_video``); docs/perception.md gives what they buy.
    """

    def __init__(
        self,
        perception: PerceptionProfile,
        mode: RunMode = "video",
        model_path: str | None = None,
    ) -> None:
        from mediapipe.tasks.python import vision
        from mediapipe.tasks.python.core.base_options import BaseOptions

        if mode not in ("image", "video"):
            raise ValueError(f"mode must be 'image' or 'video', got {mode!r}")
        self.mode: RunMode = mode
        self.perception = perception
        self.model_path = resolve_model_path(model_path or perception.model_path)
        _, origin = model_origin(model_path or perception.model_path)
        self.retries_attempted = 0
        self.retries_succeeded = 0
        self._last_timestamp_ms = -1
        self._closed = False
        self._mirror_ensemble = mode == "image" and perception.image_mirror_ensemble
        wants_retry = bool(perception.retry_passes) and (mode == "image" or perception.retry_in_video)

        def create(running_mode: Any) -> Any:
            return vision.HandLandmarker.create_from_options(
                vision.HandLandmarkerOptions(
                    base_options=BaseOptions(model_asset_path=str(self.model_path)),
                    running_mode=running_mode,
                    num_hands=perception.num_hands,
                    min_hand_detection_confidence=perception.min_detection_confidence,
                    min_hand_presence_confidence=perception.min_presence_confidence,
                    min_tracking_confidence=perception.min_tracking_confidence,
                )
            )

        try:
            if mode == "video":
                self._landmarker = create(vision.RunningMode.VIDEO)
                self._image_landmarker = create(vision.RunningMode.IMAGE) if wants_retry else None
            else:
                self._landmarker = create(vision.RunningMode.IMAGE)
                self._image_landmarker = self._landmarker if wants_retry else None
        except (RuntimeError, ValueError) as exc:
            raise HandpilotError(
                f"MediaPipe cannot load the hand landmarker model {self.model_path} (from {origin}): {exc}",
                unloadable_model_hint(origin),
            ) from None

    def detect(self, image_bgr: np.ndarray, t_s: float, frame_index: int = 0, source: str = "") -> HandFrame:
        """The hands in one BGR image captured at ``t_s`` (seconds; video mode needs them increasing)."""
        if self._closed:
            raise ValueError("the landmarker is closed")
        if image_bgr.ndim != 3 or image_bgr.shape[2] != 3 or image_bgr.dtype != np.uint8:
            raise ValueError(f"expected an HxWx3 uint8 BGR image, got {image_bgr.shape} {image_bgr.dtype}")
        import cv2

        height, width = image_bgr.shape[:2]
        if max(height, width) > MAX_SIDE_PX:  # the landmarks are normalised: the same image, read smaller
            factor = MAX_SIDE_PX / max(height, width)
            image_bgr = cv2.resize(image_bgr, None, fx=factor, fy=factor, interpolation=cv2.INTER_AREA)
        rgb = cv2.cvtColor(image_bgr, cv2.COLOR_BGR2RGB)  # 10x faster than a reversed-axis copy on HD frames
        if self.mode == "video":
            # VIDEO mode wants strictly increasing integer milliseconds; equal stamps would be refused.
            timestamp_ms = max(round(t_s * 1000.0), self._last_timestamp_ms + 1)
            self._last_timestamp_ms = timestamp_ms
            hands = self._run_video(rgb, timestamp_ms)
        elif self._mirror_ensemble:
            hands = self._both_views(rgb, "direct")
        else:
            hands = self._run_image(rgb)
        if not hands and self._image_landmarker is not None:
            hands = self._retry(rgb)
        return HandFrame(
            t_s=float(t_s),
            frame_index=frame_index,
            width_px=width,
            height_px=height,
            hands=tuple(hands),
            source=source,
        )

    def _run_video(self, rgb: np.ndarray, timestamp_ms: int) -> list[HandObservation]:
        import mediapipe as mp

        image = mp.Image(image_format=mp.ImageFormat.SRGB, data=rgb)
        return _observations(self._landmarker.detect_for_video(image, timestamp_ms))

    def _run_image(self, rgb: np.ndarray) -> list[HandObservation]:
        import mediapipe as mp

        landmarker = self._image_landmarker or self._landmarker
        return _observations(landmarker.detect(mp.Image(image_format=mp.ImageFormat.SRGB, data=rgb)))

    def _run_pass(self, rgb: np.ndarray, name: Literal["direct", "pad", "flip"]) -> list[HandObservation]:
        """One image-mode pass over an RGB image, landmarks mapped back to that image's coordinates."""
        if name == "direct":
            return self._run_image(rgb)
        if name == "flip":
            return [_mirrored(h) for h in self._run_image(np.ascontiguousarray(rgb[:, ::-1]))]
        import cv2

        height, width = rgb.shape[:2]
        border = max(1, round(self.perception.retry_pad_fraction * max(width, height)))
        padded = cv2.copyMakeBorder(rgb, border, border, border, border, cv2.BORDER_CONSTANT, value=(0, 0, 0))
        return [_unpadded(h, border, width, height) for h in self._run_image(padded)]

    def _both_views(self, rgb: np.ndarray, name: Literal["direct", "pad"]) -> list[HandObservation]:
        """A pass over the image and over its mirror, merged (``merge_mirror_views``)."""
        mirrored = [_mirrored(h) for h in self._run_pass(np.ascontiguousarray(rgb[:, ::-1]), name)]
        return merge_mirror_views(self._run_pass(rgb, name), mirrored)

    def _retry(self, rgb: np.ndarray) -> list[HandObservation]:
        """The profile's retry passes on a frame with no hand, in order; the first that finds one wins.

        With the mirror ensemble each pass runs on both views, so ``flip`` (the mirror of the direct
        pass, already run) is skipped.
        """
        self.retries_attempted += 1
        for name in self.perception.retry_passes:
            if self._mirror_ensemble:
                if name == "flip":
                    continue
                hands = self._both_views(rgb, name)
            else:
                hands = self._run_pass(rgb, name)
            if hands:
                self.retries_succeeded += 1
                return hands
        return []

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._landmarker.close()
        if self._image_landmarker is not None and self._image_landmarker is not self._landmarker:
            self._image_landmarker.close()

    def __enter__(self) -> Landmarker:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
