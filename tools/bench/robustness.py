"""Robustness of the pose and finger reading to what strangers' photos do to a hand (issue 17).

    uv run python tools/bench/robustness.py               # every perturbation, judged (exit 1 on a miss)
    uv run python tools/bench/robustness.py --only small,rotate+45,turn+60
    uv run python tools/bench/robustness.py --single      # the single read only, judged (no augmented read)
    uv run python tools/bench/robustness.py --write-samples /tmp/robust   # also save a few perturbed images
                                                          # (to check them with `handpilot classify --json --no-augment`)

The held-out photos that issue 17 measures on (other people, phones and webcams) are kept away on
purpose; this bench makes their known troubles from the shared photos instead: every labelled image
of ../shared/data is perturbed, read by MediaPipe (IMAGE mode, default profile, exactly as
``handpilot classify --no-augment`` reads a photo: ``Landmarker.detect`` then the shipped recogniser) and scored.

Images (never copied into the repository; landmarks cached under $TMPDIR/handpilot-bench):
- webcam-fingers (240 frames, N raised fingers; the hand's box from labels.csv): 0-hand fist,
  1-hand any ``point_*``, 2-hand ``v_sign``, 5-hand ``open_palm``; the 22 3-hands that show the OK
  sign (``WEBCAM_OK``, by eye: the thumb's tip meets the curled index's in a ring) ``ok``; the other
  3-hands (the thumb lies across the curled index) and the 4-hands are scored for their count only.
  The count is scored for all.
- stills of the shared videos (every 4th frame of the ranges labelled by eye in tools/bench/gestures.py:
  open palm, fist, thumbs up; a frame that the per-frame labels, VIDEO_SHAPES, call something else, a
  transition, is left out: selfie frame 28, the first closing frame), the hand's box from MediaPipe's
  landmarks of the unperturbed frame.
- the MediaPipe sample thumbs-ups (one hand each).

Perturbations (each from the unperturbed image): ``small`` (the whole image scaled so the hand is
about 100 px), ``crop100`` (a square around the hand's box, 1.3 times its longer side, as 100x100 px: a hand-crop
data set's image), ``stretch-x``/``stretch-y`` (x4/3 along one axis: a 4:3 photo squeezed square),
``rotate±25``/``rotate±45`` (in-plane, about the hand's centre), ``mirror`` (a left hand for a right
one), ``cut-wrist`` / ``cut-left`` / ``cut-right`` (the image ends inside the hand: its lowest 30 %, or
the 20 % on the image's left or right of the box, is cut away), ``blur-jpeg`` (Gaussian blur sigma
2 px, then JPEG quality 20), ``occlude`` (something in front of the hand: a grey bar across 55-75 % of
its box's height, over the palm, where an OK's ring usually closes); ``upside-down`` (the image turned
half a turn, reported, not judged nor counted in the totals: ``REPORTED``; the thumbs-up stills then show
thumbs-downs, the only real-image thumbs-downs the bench has).

A cut or a bar that takes away what defines the label no longer shows that label: an image is not
judged for its pose when a landmark defining it (``DEFINING_LANDMARKS``: a thumbs pose's thumb tip
and IP joint, a pointing index's tip, the V's two tips, the palm's four fingertips, the OK's five
tips) lay, in MediaPipe's reading of the unperturbed image, in the part taken away or within
``CUT_MARGIN`` of it; its count (but a fist's 0) is not judged when any fingertip did (which fingers are
raised is not labelled). Both are reported. (The bench used to judge a thumbs-up whose thumb ``cut-right`` had
taken away as a thumbs-up.) A label that wants fingers curled (a fist's four, a thumbs pose's four,
a pointing hand's other three, a V's last two) also needs at least one of those fingers' bends (their
PIP joints, ``CURLED_BENDS``) left by a cut: fingers that run into the image's edge may be curled or
extended beyond it, which no person can tell (``cut-left`` used to judge the selfie's thumbs-ups whose
curled fingers it cut off at their knuckles, read ``open_palm``, as thumbs-ups). A bar in front of the
hand does not need them: an extended finger would show beyond it.

The judged read is the one ``handpilot classify`` gives by default (``--augment``), the one the held-out
photos are measured with: each detected hand read again in a copy of the still cropped square about
it and squeezed wider (``wide``, controller/perception/rereads.py; the pose the readings'
confidences favour, or none when they draw different hands, gestures/combined_reads.py). The single read (``classify --no-augment``) is
printed beside it; ``--single`` skips the augmented read and judges the single read instead. A wrong
pose is split into another pose named (a command could come of it) and ``none`` (none could).

Turned views (``turn0``, ``turn±30``, ``turn±60``, reported, not judged): no camera takes them.
MediaPipe's 3-D world landmarks of each unperturbed image, turned about the vertical axis and seen
by a pinhole camera (``synthetic_views.turned_view``): an OK ring or a palm seen from the side, the
hand's shape a real photo's, not the model hand's. ``turn0`` is their baseline: MediaPipe's world
reading is not its image reading (about 5 % of the hand's size apart), so the turns are to be read
against ``turn0``, not against the photos. The recogniser reads only the 2-D points for its finger
states; the world landmarks it uses (packing) are turned with the hand, which does not change them.

Direction-bound poses: at 45 degrees a pointing finger or a thumb is diagonal, which the recogniser
refuses on purpose (a diagonal finger names no direction); so at ``rotate±45`` pointing and thumbs
are reported, not judged.

Goals (judged, exit 1 on a miss), the held-out photos' targets applied per image perturbation: pose
right >= 0.95 of the detected hands under every perturbation and >= 0.97 over all; finger count right
>= 0.95 under every perturbation. Detection (MediaPipe's, not ours) is reported.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import inspect
import json
import os
import tempfile
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypedDict

import numpy as np
from gestures import VIDEO_LABELS, HandJSON, cached_hand, hand_json, shown
from goals import Judge, add_goal_arguments, stop_without_shared_data

from controller.gestures.combined_reads import DIRECT, combine, read_all
from controller.gestures.evaluate import evaluate, report_text
from controller.gestures.poses import DEFAULT_RECOGNIZER, PoseRecognizer, RuleRecognizer
from controller.gestures.synthetic_views import turned_view
from controller.messages import HandFrame, PoseEstimate
from controller.profile import PerceptionProfile
from controller.shared_data import SHARED_DATA

REPO = Path(__file__).resolve().parents[2]
WEBCAM = SHARED_DATA / "images" / "webcam-fingers"
SAMPLES = SHARED_DATA / "images" / "mediapipe-samples"
VIDEOS = SHARED_DATA / "video"
SAMPLE_THUMBS = ("thumbs-up.png", "hand_thumb_up.jpg")
VIDEO_STEP = 4  # every 4th frame of a labelled range becomes a still
WEBCAM_POSES = {0: "fist", 1: "point_*", 2: "v_sign", 5: "open_palm"}
# The 3-hand frames that show the OK sign (by eye, this session, from crops of every 3-hand frame: the
# thumb's tip meets the curled index's tip in a ring, middle, ring and little finger up). The other 18
# 3-hands (the thumb lies across the curled index, no ring; one too blurred to tell) stay count-only.
WEBCAM_OK = frozenset(
    f"{name}.jpg"
    for name in (
        "1528664299.56_pic00058", "1528664299.56_pic00060", "1528664299.56_pic00150", "15_pic00029", "2_pic00219",
        "2_pic00222", "2_pic00223", "2_pic00235", "2_pic00238", "2_pic00256", "2_pic00257", "3_1528499009.07_pic00039",
        "3_1528505750.77_pic00023", "3_1528505750.77_pic00032", "3_1528505750.77_pic00034", "3_pic00010",
        "3_pic00013", "3_pic00024", "55_pic00029", "996_pic00052", "996_pic00055", "996_pic00056",
    )
)  # fmt: skip
# What defines each label, as landmarks (MediaPipe's numbering): a cut that takes any of them away
# leaves an image that no longer shows the label, so it is not judged as that label (thumbs: the
# thumb's last two joints; a count: every fingertip, since which fingers are raised is not labelled).
DEFINING_LANDMARKS: dict[str, tuple[int, ...]] = {
    "fist": (),
    "thumbs_up": (3, 4),
    "thumbs_down": (3, 4),
    "point_*": (8,),
    "v_sign": (8, 12),
    "open_palm": (8, 12, 16, 20),
    "ok": (4, 8, 12, 16, 20),
}
# ... and a label that wants fingers curled (a fist's four, a thumbs pose's four, a pointing hand's
# other three, a V's last two) shows them curled by their bends: a cut or a bar that hides every one
# of those fingers' PIP joints leaves fingers that end at the cut, which a person cannot tell curled
# from extended beyond it. At least one of them must stay in sight.
CURLED_BENDS: dict[str, tuple[int, ...]] = {
    "fist": (6, 10, 14, 18),
    "thumbs_up": (6, 10, 14, 18),
    "thumbs_down": (6, 10, 14, 18),
    "point_*": (10, 14, 18),
    "v_sign": (14, 18),
    "open_palm": (),
    "ok": (),
}
COUNT_LANDMARKS = (4, 8, 12, 16, 20)
CUT_MARGIN = 0.05  # of the hand box's longer side: a tip this close to the cut loses its fingertip's pad
DIRECTION_BOUND = ("point_*", "thumbs_up", "thumbs_down")
SMALL_HAND_PX = 100.0
STRETCH = 4.0 / 3.0  # a 4:3 photo squeezed into a square (as data sets and thumbnails do), either way
Box = tuple[float, float, float, float]  # xmin, ymin, xmax, ymax in pixels


@dataclass(frozen=True)
class Item:
    """One labelled image: where it comes from, its pose (None: count only), its finger count, its hand box."""

    name: str
    load: Callable[[], np.ndarray]
    pose: str | None
    fingers: int | None
    box: Box | None  # None: taken from MediaPipe's unperturbed landmarks


def _read(path: Path) -> Callable[[], np.ndarray]:
    def load() -> np.ndarray:
        import cv2

        image = cv2.imread(str(path))
        if image is None:
            raise SystemExit(f"{path}: not a readable image")
        return image

    return load


_DECODED: dict[Path, dict[int, np.ndarray]] = {}


def _video_frame(path: Path, index: int, wanted: frozenset[int]) -> Callable[[], np.ndarray]:
    """Frame ``index`` of a video; the first call decodes the video once and keeps the ``wanted`` frames."""

    def load() -> np.ndarray:
        if path not in _DECODED:
            import cv2

            capture = cv2.VideoCapture(str(path))
            frames, number = {}, 0
            while True:
                ok, image = capture.read()
                if not ok:
                    break
                if number in wanted:
                    frames[number] = image
                number += 1
            capture.release()
            _DECODED[path] = frames
        if index not in _DECODED[path]:
            raise SystemExit(f"{path}: frame {index} not readable")
        return _DECODED[path][index]

    return load


def items() -> list[Item]:
    """Every labelled image of the shared data this bench perturbs."""
    out = []
    with (WEBCAM / "labels.csv").open(newline="") as handle:
        for row in csv.DictReader(handle):
            n = int(row["class"][0])
            box = (float(row["xmin"]), float(row["ymin"]), float(row["xmax"]), float(row["ymax"]))
            pose = "ok" if row["filename"] in WEBCAM_OK else WEBCAM_POSES.get(n)
            out.append(Item(f"webcam/{row['filename']}", _read(WEBCAM / row["filename"]), pose, n, box))
    for name, ranges in VIDEO_LABELS.items():
        stills = [
            (index, pose)
            for first, last, pose in ranges
            for index in range(first, last + 1, VIDEO_STEP)
            if shown(name, index) == pose  # a frame the per-frame labels call a transition is no still of the pose
        ]
        wanted = frozenset(index for index, _ in stills)
        for index, pose in stills:
            out.append(Item(f"video/{name}#{index}", _video_frame(VIDEOS / name, index, wanted), pose, None, None))
    for name in SAMPLE_THUMBS:
        out.append(Item(f"sample/{name}", _read(SAMPLES / name), "thumbs_up", None, None))
    return out


# --- perturbations: (image, hand box) -> image -------------------------------------------------------


def _affine(image: np.ndarray, matrix: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    import cv2

    return cv2.warpAffine(image, matrix, size, flags=cv2.INTER_AREA, borderMode=cv2.BORDER_REPLICATE)


def _scaled(image: np.ndarray, fx: float, fy: float) -> np.ndarray:
    import cv2

    height, width = image.shape[:2]
    size = (max(1, round(width * fx)), max(1, round(height * fy)))
    interpolation = cv2.INTER_AREA if fx * fy < 1.0 else cv2.INTER_LINEAR
    return cv2.resize(image, size, interpolation=interpolation)


def small(image: np.ndarray, box: Box) -> np.ndarray:
    side = max(box[2] - box[0], box[3] - box[1])
    factor = min(1.0, SMALL_HAND_PX / side)
    return _scaled(image, factor, factor)


def crop100(image: np.ndarray, box: Box) -> np.ndarray:
    """A hand-crop data set's image: a square around the hand's box (1.3 times its longer side), 100x100 px."""
    import cv2

    side = 1.3 * max(box[2] - box[0], box[3] - box[1])
    cx, cy = (box[0] + box[2]) / 2, (box[1] + box[3]) / 2
    padded = cv2.copyMakeBorder(image, int(side), int(side), int(side), int(side), cv2.BORDER_REPLICATE)
    x0, y0 = int(cx - side / 2 + side), int(cy - side / 2 + side)
    square = padded[y0 : y0 + int(side), x0 : x0 + int(side)]
    return cv2.resize(square, (100, 100), interpolation=cv2.INTER_AREA)


def rotate(degrees: float) -> Callable[[np.ndarray, Box], np.ndarray]:
    def perturb(image: np.ndarray, box: Box) -> np.ndarray:
        import cv2

        height, width = image.shape[:2]
        centre = ((box[0] + box[2]) / 2, (box[1] + box[3]) / 2)
        return _affine(image, cv2.getRotationMatrix2D(centre, degrees, 1.0), (width, height))

    return perturb


def upside_down(image: np.ndarray, box: Box) -> np.ndarray:
    """The image turned half a turn: a thumbs-up shows a thumbs-down, the arm coming from above (reported)."""
    return np.ascontiguousarray(image[::-1, ::-1])


def mirror(image: np.ndarray, box: Box) -> np.ndarray:
    return np.ascontiguousarray(image[:, ::-1])


@dataclass(frozen=True)
class Cut:
    """The image ends inside the hand: everything beyond a line ``fraction`` of the hand's box in from one side is gone.

    ``side``: "bottom" (the wrist's side of an upright hand), "left" or "right" of the image.
    """

    side: str
    fraction: float

    def bound_px(self, box: Box) -> float:
        if self.side == "bottom":
            return box[3] - self.fraction * (box[3] - box[1])
        if self.side == "left":
            return box[0] + self.fraction * (box[2] - box[0])
        return box[2] - self.fraction * (box[2] - box[0])

    def __call__(self, image: np.ndarray, box: Box) -> np.ndarray:
        bound = int(self.bound_px(box))
        if self.side == "bottom":
            return np.ascontiguousarray(image[: max(8, bound)])
        if self.side == "left":
            return np.ascontiguousarray(image[:, bound:])
        return np.ascontiguousarray(image[:, :bound])

    def kept(self, points_px: np.ndarray, box: Box) -> np.ndarray:
        """Which of ``points_px`` (N, 2) stay in the image, ``CUT_MARGIN`` of the box clear of the cut."""
        margin = CUT_MARGIN * max(box[2] - box[0], box[3] - box[1])
        bound = self.bound_px(box)
        if self.side == "bottom":
            return np.asarray(points_px[:, 1] < bound - margin)
        if self.side == "left":
            return np.asarray(points_px[:, 0] > bound + margin)
        return np.asarray(points_px[:, 0] < bound - margin)


@dataclass(frozen=True)
class Occluder:
    """Something in front of the hand: a flat grey bar across its box, from ``top`` to ``bottom`` of its height."""

    top: float
    bottom: float

    def rows_px(self, box: Box) -> tuple[float, float]:
        height = box[3] - box[1]
        return box[1] + self.top * height, box[1] + self.bottom * height

    def __call__(self, image: np.ndarray, box: Box) -> np.ndarray:
        top, bottom = self.rows_px(box)
        pad = 0.1 * (box[2] - box[0])
        hidden = image.copy()
        hidden[max(0, int(top)) : max(0, int(bottom)), max(0, int(box[0] - pad)) : max(0, int(box[2] + pad))] = 128
        return hidden

    def kept(self, points_px: np.ndarray, box: Box) -> np.ndarray:
        """Which of ``points_px`` (N, 2) stay in sight, ``CUT_MARGIN`` of the box clear of the bar."""
        margin = CUT_MARGIN * max(box[2] - box[0], box[3] - box[1])
        top, bottom = self.rows_px(box)
        return np.asarray((points_px[:, 1] < top - margin) | (points_px[:, 1] > bottom + margin))


def blur_jpeg(image: np.ndarray, box: Box) -> np.ndarray:
    import cv2

    blurred = cv2.GaussianBlur(image, (0, 0), 2.0)
    ok, encoded = cv2.imencode(".jpg", blurred, [cv2.IMWRITE_JPEG_QUALITY, 20])
    assert ok
    decoded = cv2.imdecode(encoded, cv2.IMREAD_COLOR)
    assert decoded is not None  # the bytes cv2.imencode just wrote
    return decoded


PERTURBATIONS: dict[str, Callable[[np.ndarray, Box], np.ndarray]] = {
    "original": lambda image, box: image,
    "small": small,
    "crop100": crop100,
    "stretch-x": lambda image, box: _scaled(image, STRETCH, 1.0),
    "stretch-y": lambda image, box: _scaled(image, 1.0, STRETCH),
    "rotate+25": rotate(25.0),
    "rotate-25": rotate(-25.0),
    "rotate+45": rotate(45.0),
    "rotate-45": rotate(-45.0),
    "mirror": mirror,
    "cut-wrist": Cut("bottom", 0.3),
    "cut-left": Cut("left", 0.2),
    "cut-right": Cut("right", 0.2),
    "blur-jpeg": blur_jpeg,
    "occlude": Occluder(0.55, 0.75),
    "upside-down": upside_down,
}
UNJUDGED_DIRECTIONS = {"rotate+45", "rotate-45"}
# Reported, not judged nor in the totals: no real thumbs-down photo is shared, so the thumbs-up stills turned
# half a turn stand in for them (MediaPipe reads the turned image, unlike the turned views below); the other
# poses are shown upside down, which people seldom do, so they are there only to see what the turn costs.
REPORTED = {"upside-down": {"thumbs_up": "thumbs_down"}}  # perturbation -> how its labels change
# Views no camera took: MediaPipe's 3-D world landmarks of each unperturbed image turned about the
# vertical axis (synthetic_views.turned_view), the hand seen from its side: an OK ring edge-on, a palm
# side-on. The hand's shape is MediaPipe's reading of a real photo, not the model hand's.
TURNS_DEG = {"turn0": 0.0, "turn+30": 30.0, "turn-30": -30.0, "turn+60": 60.0, "turn-60": -60.0}
TURN_IMAGE_PX = (640, 480)


# --- landmarks, cached ---------------------------------------------------------------------------------


def _cache_path(perturbation: str, perception: PerceptionProfile, kind: str = "robustness") -> Path:
    """Where the readings ``kind`` ("robustness": the single read; "reread": the augmented views) are cached."""
    digest = hashlib.sha256(perception.model_dump_json().encode())
    digest.update((REPO / "controller" / "perception" / "landmarker.py").read_bytes())
    if kind == "reread":
        digest.update((REPO / "controller" / "perception" / "rereads.py").read_bytes())
    perturb = PERTURBATIONS[perturbation]
    hides = isinstance(perturb, Cut | Occluder)
    source = inspect.getsource(type(perturb)) + repr(perturb) if hides else inspect.getsource(perturb)
    digest.update(source.encode())  # what the perturbation does
    digest.update(f"{perturbation} {VIDEO_STEP} {SMALL_HAND_PX} {SAMPLE_THUMBS}".encode())
    if perturbation.startswith("stretch"):
        digest.update(f"{STRETCH}".encode())
    folder = Path(os.environ.get("TMPDIR", tempfile.gettempdir())) / "handpilot-bench"
    return folder / f"{kind}-{perturbation}-{digest.hexdigest()[:12]}.json"


class Reading(TypedDict):
    """MediaPipe's reading of one image as ``landmarks`` caches it: the image's size (px) and the hands found."""

    w: int
    h: int
    hands: list[HandJSON]


class View(HandJSON):
    """A hand read again in another view of its image (``rereadings``), mapped back to the image."""

    view: str


def _reading(frame: HandFrame) -> Reading:
    return {"w": frame.width_px, "h": frame.height_px, "hands": [hand_json(h) for h in frame.hands]}


def landmark_box(entry: Reading) -> Box | None:
    """The first hand's landmarks' bounding box in pixels (x0, y0, x1, y1); None for no hand."""
    hands = entry["hands"]
    if not hands:
        return None
    points = np.asarray(hands[0]["image"])[:, :2] * (entry["w"], entry["h"])
    (x0, y0), (x1, y1) = points.min(axis=0), points.max(axis=0)
    return float(x0), float(y0), float(x1), float(y1)


def landmarks(
    perturbation: str, all_items: list[Item], boxes: dict[str, Box], perception: PerceptionProfile,
    samples: Path | None = None,
) -> dict[str, Reading]:  # fmt: skip
    """MediaPipe's reading of every item under ``perturbation`` (item name -> w, h, hands), cached."""
    cache = _cache_path(perturbation, perception)
    if cache.is_file() and samples is None:
        cached: dict[str, Reading] = json.loads(cache.read_text())
        return cached
    import cv2

    from controller.perception.landmarker import Landmarker
    from controller.perception.quiet import native_stderr_silenced

    perturb = PERTURBATIONS[perturbation]
    out: dict[str, Reading] = {}
    with native_stderr_silenced(), Landmarker(perception, mode="image") as landmarker:
        for index, item in enumerate(all_items):
            box = item.box or boxes.get(item.name)
            if box is None and perturbation != "original":
                continue
            image = perturb(item.load(), box or (0.0, 0.0, 1.0, 1.0))
            if samples is not None and index % 40 == 0:
                target = samples / perturbation / (item.name.replace("/", "_").replace("#", "_") + ".png")
                target.parent.mkdir(parents=True, exist_ok=True)
                cv2.imwrite(str(target), image)
            out[item.name] = _reading(landmarker.detect(image, 0.0, index, item.name))
    cache.parent.mkdir(parents=True, exist_ok=True)
    cache.write_text(json.dumps(out))
    return out


def rereadings(
    perturbation: str, all_items: list[Item], boxes: dict[str, Box], single: dict[str, Reading],
    perception: PerceptionProfile,
) -> dict[str, list[View]]:  # fmt: skip
    """Each detected hand of ``single`` read again in the ``wide`` view (as ``classify --augment`` does), cached.

    Item name -> the views that found the hand again (view, handedness, image, world), mapped back.
    """
    cache = _cache_path(perturbation, perception, "reread")
    if cache.is_file():
        cached: dict[str, list[View]] = json.loads(cache.read_text())
        return cached
    from controller.perception.landmarker import Landmarker
    from controller.perception.quiet import native_stderr_silenced
    from controller.perception.rereads import WIDE, reread

    perturb = PERTURBATIONS[perturbation]
    out: dict[str, list[View]] = {}
    with native_stderr_silenced(), Landmarker(perception, mode="image") as landmarker:
        for item in all_items:
            entry = single.get(item.name)
            if entry is None or not entry["hands"]:
                continue
            hands = entry["hands"]
            image = perturb(item.load(), item.box or boxes.get(item.name) or (0.0, 0.0, 1.0, 1.0))
            again = reread(landmarker, image, cached_hand(hands[0]))
            out[item.name] = [] if again is None else [{"view": WIDE, **hand_json(again)}]
    cache.parent.mkdir(parents=True, exist_ok=True)
    cache.write_text(json.dumps(out))
    return out


def augmented_readings(
    single: dict[str, Reading], rereads: dict[str, list[View]], recognizer: PoseRecognizer
) -> tuple[dict[str, Reading], dict[str, PoseEstimate]]:
    """``single`` with each first hand replaced by the combination of its readings (gestures/combined_reads.py).

    And the combination's estimate per item: it may name no pose where each reading names one.
    """
    out, estimates = dict(single), {}
    for name, views in rereads.items():
        entry = single[name]
        hands = entry["hands"]
        width, height = entry["w"], entry["h"]
        readings = [(DIRECT, cached_hand(hands[0])), *((v["view"], cached_hand(v)) for v in views)]
        chosen = combine(read_all(readings, recognizer, width, height), width, height)
        out[name] = {**entry, "hands": [hand_json(chosen.hand), *hands[1:]]}
        estimates[name] = chosen.estimate
    return out, estimates


def turned_readings(original: dict[str, Reading], yaw_deg: float) -> dict[str, Reading]:
    """Every detected hand of ``original`` seen turned ``yaw_deg`` about the vertical axis, in the readings' format."""
    width, height = TURN_IMAGE_PX
    out: dict[str, Reading] = {}
    for name, entry in original.items():
        hands = entry["hands"]
        if not hands or hands[0]["world"] is None:
            continue
        image_px, world_m = turned_view(np.asarray(hands[0]["world"]), yaw_deg)
        image = np.column_stack(((image_px[:, 0] + width / 2) / width, (image_px[:, 1] + height / 2) / height))
        hand: HandJSON = {
            "handedness": hands[0]["handedness"],
            "image": np.column_stack((image, np.zeros(len(image)))).tolist(),
            "world": world_m.tolist(),
        }
        out[name] = {"w": width, "h": height, "hands": [hand]}
    return out


# --- scoring --------------------------------------------------------------------------------------------


def pose_group(pose: str) -> str:
    return "point_*" if pose.startswith("point_") else pose


@dataclass
class Scores:
    detected: int = 0
    total: int = 0
    pose_right: int = 0
    pose_total: int = 0
    count_right: int = 0
    count_total: int = 0
    pose_none: int = 0  # judged poses read as no pose: wrong, but no command comes of them
    poses: list[tuple[str, str]] = field(default_factory=list)  # (truth, read) of every judged pose


def cut_away(
    cut: Cut | Occluder, all_items: list[Item], original: dict[str, Reading], boxes: dict[str, Box]
) -> tuple[set[str], set[str]]:
    """The items whose pose, and those whose finger count, ``cut`` takes away (``DEFINING_LANDMARKS``).

    Read from MediaPipe's landmarks of the unperturbed image: where the label's landmarks lay before the cut.
    """
    poses, counts = set(), set()
    cuts = isinstance(cut, Cut)  # a bar in front of the hand leaves an extended finger in sight beyond it
    for item in all_items:
        box = item.box or boxes.get(item.name)
        entry = original.get(item.name)
        if box is None or entry is None or not entry["hands"]:
            continue
        hands = entry["hands"]
        points = np.asarray(hands[0]["image"])[:, :2] * (entry["w"], entry["h"])
        kept = cut.kept(points, box)
        if item.pose is not None:
            bends = list(CURLED_BENDS[item.pose])
            if not kept[list(DEFINING_LANDMARKS[item.pose])].all() or (cuts and bends and not kept[bends].any()):
                poses.add(item.name)
        if item.fingers and not kept[list(COUNT_LANDMARKS)].all():
            counts.add(item.name)
    return poses, counts


def score(
    perturbation: str, readings: dict[str, Reading], all_items: list[Item], recognizer: PoseRecognizer,
    verbose: bool, cut: tuple[set[str], set[str]] = (set(), set()), title: str = "",
    estimates: dict[str, PoseEstimate] | None = None,
) -> Scores:  # fmt: skip
    """Pose and count right of the detected hands; ``cut``: items whose pose / count the image no longer shows.

    ``estimates``: per item, the first hand's reading as combined (augmented read) instead of its classification."""
    truth, predicted, names = [], [], []
    count_truth, count_read, count_names = [], [], []
    scores = Scores()
    unjudged: Counter[str] = Counter()
    cut_poses, cut_counts = cut
    for item in all_items:
        entry = readings.get(item.name)
        if entry is None:
            continue
        scores.total += 1
        hands = entry["hands"]
        if not hands:
            continue
        scores.detected += 1
        h = hands[0]
        hand = cached_hand(h)
        estimate = (estimates or {}).get(item.name) or recognizer.classify(hand, entry["w"], entry["h"])
        read = pose_group(estimate.pose.value)
        label = REPORTED.get(perturbation, {}).get(item.pose or "", item.pose)
        if label is not None and item.name in cut_poses:
            unjudged[f"{label} cut away -> {read}"] += 1
        elif label is not None:
            if perturbation in UNJUDGED_DIRECTIONS and label in DIRECTION_BOUND:
                unjudged[f"{label} -> {read}"] += 1
            else:
                truth.append(label)
                predicted.append(read)
                names.append(item.name)
        if item.fingers is not None and item.name not in cut_counts:
            count_truth.append(f"{item.fingers} fingers")
            count_read.append(f"{estimate.fingers.count()} fingers")
            count_names.append(item.name)
    poses = evaluate(truth, predicted, names)
    counts = evaluate(count_truth, count_read, count_names)
    scores.pose_right, scores.pose_total = int(np.trace(poses.confusion)), poses.total
    scores.poses = list(zip(truth, predicted, strict=True))
    scores.pose_none = predicted.count("none")
    scores.count_right, scores.count_total = int(np.trace(counts.confusion)), counts.total
    title = title or perturbation
    print(f"== {title}: hand found in {scores.detected} of {scores.total}")
    print(report_text(poses, f"pose, {title}", max_mistakes=25 if verbose else 0))
    if unjudged:
        print(f"  not judged (diagonal direction, or the label's landmarks cut away): {dict(unjudged.most_common())}")
    if cut_counts:
        print(f"  finger count not judged (a fingertip cut away): {len(cut_counts & set(readings))} images")
    print(report_text(counts, f"finger count (webcam-fingers), {title}", max_mistakes=25 if verbose else 0))
    return scores


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--only", default="", help="comma-separated perturbations (default: all)")
    parser.add_argument("--verbose", action="store_true", help="list every mistake")
    parser.add_argument("--no-prior", action="store_true", help="the rules alone")
    parser.add_argument("--world", action="store_true", help="finger states from MediaPipe's 3-D world landmarks")
    parser.add_argument("--write-samples", type=Path, default=None, help="save every 40th perturbed image here")
    parser.add_argument("--single", action="store_true",
                        help="judge the single read (classify --no-augment) and skip the augmented read, classify's default")  # fmt: skip
    add_goal_arguments(parser)
    args = parser.parse_args()
    stop_without_shared_data("robustness")
    known = [*PERTURBATIONS, *TURNS_DEG]
    chosen = [p for p in args.only.split(",") if p] or known
    unknown = sorted(set(chosen) - set(known))
    if unknown:
        parser.error(f"--only: unknown perturbation(s) {', '.join(unknown)}; choose from {', '.join(known)}")
    judge = Judge("robustness", args.goal)
    recognizer: PoseRecognizer = (
        RuleRecognizer(use_prior=not args.no_prior, use_world=args.world)
        if args.no_prior or args.world
        else DEFAULT_RECOGNIZER
    )
    perception = PerceptionProfile()
    all_items = items()
    original = landmarks("original", all_items, {}, perception, args.write_samples)
    boxes = {name: box for name, entry in original.items() if (box := landmark_box(entry)) is not None}
    total, turned, augmented = Scores(), Scores(), Scores()
    side_by_side: list[tuple[str, Scores, Scores]] = []
    for perturbation in chosen:
        cut: tuple[set[str], set[str]] = (set(), set())
        if perturbation in TURNS_DEG:
            readings = turned_readings(original, TURNS_DEG[perturbation])
        elif perturbation == "original":
            readings = original
        else:
            readings = landmarks(perturbation, all_items, boxes, perception, args.write_samples)
            perturb = PERTURBATIONS[perturbation]
            if isinstance(perturb, Cut | Occluder):
                cut = cut_away(perturb, all_items, original, boxes)
        s = score(perturbation, readings, all_items, recognizer, args.verbose, cut)
        if perturbation not in REPORTED:
            _add(turned if perturbation in TURNS_DEG else total, s)
        judged = s
        if perturbation not in TURNS_DEG and not args.single:  # a turned view has no image to read again
            rereads = rereadings(perturbation, all_items, boxes, readings, perception)
            title = f"{perturbation}, augmented (classify --augment)"
            combined, estimates = augmented_readings(readings, rereads, recognizer)
            judged = score(perturbation, combined, all_items, recognizer, args.verbose, cut, title, estimates)
            if perturbation not in REPORTED:
                _add(augmented, judged)
            side_by_side.append((perturbation, s, judged))
        if perturbation in REPORTED:
            print(f"{perturbation} (reported, not judged): pose {judged.pose_right / max(judged.pose_total, 1):.3f}, "
                  f"count {judged.count_right / max(judged.count_total, 1):.3f}")  # fmt: skip
        elif perturbation in TURNS_DEG:
            print(f"turned view {perturbation} (reported): pose {s.pose_right / max(s.pose_total, 1):.3f}, "
                  f"count {s.count_right / max(s.count_total, 1):.3f}")  # fmt: skip
        else:
            judge.at_least(f"pose_{perturbation}", judged.pose_right / max(judged.pose_total, 1), 0.95)
            judge.at_least(f"count_{perturbation}", judged.count_right / max(judged.count_total, 1), 0.95)
        print()
    if total.total:
        print(
            f"image perturbations: hand found in {total.detected} of {total.total} ({total.detected / total.total:.3f})"
        )
        overall = total if args.single else augmented
        truth, read = zip(*overall.poses, strict=True) if overall.poses else ((), ())
        read_name = "single read" if args.single else "augmented read"
        print(report_text(evaluate(list(truth), list(read)), f"pose, every image perturbation ({read_name})", 0))
        judge.at_least("pose_overall", overall.pose_right / max(overall.pose_total, 1), 0.97)
        judge.at_least("count_overall", overall.count_right / max(overall.count_total, 1), 0.95)
    if turned.total:
        print(f"turned views (reported, not judged): pose right {turned.pose_right / max(turned.pose_total, 1):.3f}")
    if side_by_side:
        _print_side_by_side([*side_by_side, ("all", total, augmented)])
    return judge.verdict()


def _add(into: Scores, s: Scores) -> None:
    for name in ("detected", "total", "pose_right", "pose_total", "count_right", "count_total", "pose_none"):
        setattr(into, name, getattr(into, name) + getattr(s, name))
    into.poses.extend(s.poses)


def _print_side_by_side(rows: list[tuple[str, Scores, Scores]]) -> None:
    """The single read (``classify --no-augment``; reported) beside the augmented one (``classify``'s default; judged)."""
    print("\nsingle read (reported) -> augmented read (classify's default; judged): pose right, finger count right;"
          "\n  wrong = named another pose (a wrong command could come of it) + none (no pose named);"
          f"\n  {', '.join(REPORTED)}: reported only, not in all")  # fmt: skip
    for name, single, augmented in rows:
        pose = f"{single.pose_right / max(single.pose_total, 1):.3f} -> {augmented.pose_right / max(augmented.pose_total, 1):.3f}"
        count = (f"{single.count_right / max(single.count_total, 1):.3f} -> "
                 f"{augmented.count_right / max(augmented.count_total, 1):.3f}")  # fmt: skip
        wrong = f"{_wrong(single)} -> {_wrong(augmented)} wrong"
        print(f"  {name:12s} pose {pose} ({wrong} of {single.pose_total})   count {count}")


def _wrong(s: Scores) -> str:
    """The judged poses read wrong: named another pose + read as none."""
    named = s.pose_total - s.pose_right - s.pose_none
    return f"{named}+{s.pose_none}"


if __name__ == "__main__":
    raise SystemExit(main())
