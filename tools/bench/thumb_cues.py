"""Is there a thumb cue that tells a side-on thumbs-up from a fist? Candidate cues' distributions (docs/gesture-eval.md).

    uv run python tools/bench/thumb_cues.py /tmp/forks /tmp/forks-heldout     # folders of OWNER__REPO.csv rows

Issue 17's largest miss: thumbs-ups seen from the side, the thumb raised along the fist's edge, read as
``fist`` (the fork rows of tools/bench/kazuhito_forks.py, the held-out photos). What fails is "held out of
the fist" (``geometry.thumb_held_out``); this asks whether another anatomical cue of the thumb separates
those thumbs-ups from every fist we have. Measured per hand, in the image (2-D) and, where MediaPipe
gave them, in the hand's own 3-D axes (``geometry.hand_frame``):
- ``ip_bend_deg``, ``mcp_bend_deg``: the thumb's bend at its IP and MCP joints (0 straight; a thumb
  wrapped over a fist should bend at the IP joint);
- ``along_cos``: the thumb's direction (MCP -> tip) against the hand's axis (wrist -> middle knuckle);
- ``beyond_index``: how far the tip lies beyond the index knuckle along that axis, in palm sizes;
- ``clearance``, ``standout``: the cues the recogniser uses now (``geometry.thumb_clearance``,
  ``thumb_standout``), for comparison.
Fists are judged "at risk" when every other factor of a thumbs pose already passes (the four fingers
curled and packed, the thumb extended, pointing up or down: each >= 0.5), so only the held-out cue
stands between them and a thumbs pose; those are the fists a new thumb cue must keep out. The fists:
Kazuhito00's Close rows, the shared videos' fist frames, the webcam 0-finger photos, the fork rows
labelled fist, robustness.py's perturbed and turned fists (single read; cached landmarks, computed on
the first run).

The answer is reported, not judged: the candidate (one cue, or two together) whose range over the missed
thumbs-ups holds fewest at-risk fists; one holding none would be the bar for adding it to the recogniser. A
research answer cannot be a goal (on these rows it is fixed, and "no cue separates" is no fault to mend).

Goal (judged, exit 1 on a miss; tools/bench/goals.py): what the study guards, and the shipped recogniser can
keep: at most 1 % of these fists read as a thumbs pose (turned_hands.FALSE_THUMBS_GOAL, the bar for the same
fault there: ``land`` / ``up`` from a hand that did not ask).
Exit 2 on unreadable fork input.
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import gestures as shared_bench
import kazuhito_forks as forks
import robustness
from goals import Judge, add_goal_arguments, stop_without_shared_data
from turned_hands import FALSE_THUMBS_GOAL

from controller.gestures import geometry
from controller.gestures.poses import DEFAULT_RECOGNIZER, four_fingers_curled, thumb_cues, thumb_up_down
from controller.messages import FloatArray, HandObservation, Pose
from controller.profile import PerceptionProfile

CUES = ("ip_bend_deg", "mcp_bend_deg", "along_cos", "beyond_index", "clearance", "standout")
AT_RISK = 0.5  # each other factor of a thumbs pose at least this sure
FIST_SOURCES = ("fork fist", "Kazuhito00 Close", "video fist", "webcam 0-finger", "robustness fist")  # group prefixes


@dataclass(frozen=True)
class Hand:
    """One hand's group, whether a thumbs pose is only the held-out cue away, what the shipped recogniser reads it as,
    and its cues (3-D: None without world)."""

    group: str
    at_risk: bool
    read_as: str
    image: dict[str, float]
    world: dict[str, float] | None

    @property
    def is_fist(self) -> bool:
        return self.group.startswith(FIST_SOURCES)


def _bend_deg(a: FloatArray, b: FloatArray) -> float:
    return math.degrees(math.acos(min(max(geometry.cosine(a, b), -1.0), 1.0)))


def thumb_candidates(points: FloatArray) -> dict[str, float]:
    """The candidate thumb cues of one hand's 21 points (2-D image or 3-D hand frame)."""
    size = geometry.palm_size(points)
    axis = points[geometry.MIDDLE[0]] - points[geometry.WRIST]
    length = float(np.linalg.norm(axis))
    cmc, mcp, ip, tip = (points[i] for i in geometry.THUMB)
    beyond = float((tip - points[geometry.INDEX[0]]) @ axis) / (length * size) if length * size > 0.0 else 0.0
    return {
        "ip_bend_deg": _bend_deg(ip - mcp, tip - ip),
        "mcp_bend_deg": _bend_deg(mcp - cmc, ip - mcp),
        "along_cos": geometry.cosine(tip - mcp, axis),
        "beyond_index": beyond,
        "clearance": geometry.thumb_clearance(points),
        "standout": geometry.thumb_standout(points),
    }


def measure(group: str, hand: HandObservation, width_px: int, height_px: int) -> Hand:
    """One hand's cues, and whether only the held-out cue keeps it from a thumbs pose (as ``pose_scores`` reads it)."""
    image_px, reading = DEFAULT_RECOGNIZER.reading(hand, width_px, height_px)
    world = None if hand.world_m is None else np.asarray(hand.world_m)
    curled = four_fingers_curled(reading, geometry.Packing.of(image_px, world))
    extended, _ = thumb_cues(image_px, reading, world, curled)
    up, down = thumb_up_down(image_px)
    at_risk = min(curled, extended, max(up, down)) >= AT_RISK
    framed = None if world is None else thumb_candidates(geometry.hand_frame(world))
    read_as = DEFAULT_RECOGNIZER.classify(hand, width_px, height_px).pose.value
    return Hand(group, at_risk, read_as, thumb_candidates(image_px), framed)


def fork_hands(folders: list[Path]) -> list[Hand]:
    """The fork rows labelled thumbs_up, thumbs_down or fist, grouped by label and by what they were read as."""
    mapping = forks.load_mapping(forks.MAPPING)
    out = []
    for folder in folders:
        for row in forks.read_folder(folder, mapping, DEFAULT_RECOGNIZER):
            if row.truth == "fist":
                out.append(measure(f"fork fist ({folder.name})", shared_bench.flat_hand(row.points), 1, 1))
            elif row.truth in ("thumbs_up", "thumbs_down"):
                read = "right" if row.predicted == row.truth else row.predicted
                out.append(
                    measure(f"fork {row.truth} read {read} ({folder.name})", shared_bench.flat_hand(row.points), 1, 1)
                )
    return out


def shared_hands() -> list[Hand]:
    """The shared data's fists and thumbs-ups: Kazuhito00's Close rows, the videos, the webcam fists, robustness.py's views."""
    out = []
    for row in np.loadtxt(shared_bench.KAZUHITO, delimiter=","):
        if shared_bench.KAZUHITO_CLASSES[int(row[0])] == "close":
            out.append(measure("Kazuhito00 Close", shared_bench.flat_hand(shared_bench.kazuhito_points(row)), 1, 1))
    perception = PerceptionProfile()
    for name, frames in shared_bench.video_landmarks(perception).items():
        for frame in frames:
            shown, hand = shared_bench.shown(name, frame["frame"]), shared_bench.video_hand(frame)
            if shown in ("fist", "thumbs_up") and hand is not None:
                out.append(measure(f"video {shown}", hand, frame["w"], frame["h"]))
    for item in shared_bench.webcam_landmarks(perception):
        hands = item["hands"]
        if item["fingers"] == 0 and hands:
            out.append(measure("webcam 0-finger", shared_bench.cached_hand(hands[0]), item["w"], item["h"]))
    all_items = robustness.items()
    labels = {item.name: item.pose for item in all_items}
    original = robustness.landmarks("original", all_items, {}, perception)
    boxes = {name: box for name, entry in original.items() if (box := robustness.landmark_box(entry)) is not None}
    views = {p: robustness.landmarks(p, all_items, boxes, perception) for p in robustness.PERTURBATIONS}
    views |= {t: robustness.turned_readings(original, yaw) for t, yaw in robustness.TURNS_DEG.items()}
    for view, readings in views.items():
        for name, entry in readings.items():
            label = robustness.REPORTED.get(view, {}).get(str(labels.get(name)), labels.get(name))
            hands = entry["hands"]
            if label in ("fist", "thumbs_up") and hands:
                hand = shared_bench.cached_hand(hands[0])
                out.append(measure(f"robustness {label}", hand, entry["w"], entry["h"]))
    return out


def print_table(hands: list[Hand], world: bool) -> None:
    """min / 10th / median / 90th percentile / max of every cue per group (fists: the at-risk ones only)."""
    groups: dict[str, list[dict[str, float]]] = defaultdict(list)
    totals: dict[str, int] = defaultdict(int)
    for hand in hands:
        totals[hand.group] += 1
        cues = hand.world if world else hand.image
        if cues is not None and (hand.at_risk or not hand.is_fist):
            groups[hand.group].append(cues)
    print(f"\n{'3-D, hand frame' if world else '2-D, image'}: min p10 median p90 max (fists: at risk only, of all)")
    for cue in CUES:
        print(f"  {cue}")
        for group in sorted(groups):
            values = np.array([c[cue] for c in groups[group]])
            figures = " ".join(f"{v:6.2f}" for v in np.percentile(values, (0, 10, 50, 90, 100)))
            print(f"    {group:44s} {len(values):4d} of {totals[group]:4d}  {figures}")


def fists_inside(misses: list[Hand], fists: list[Hand]) -> tuple[int, str]:
    """The candidate (one cue or two, each bounded on one side) whose range over the missed thumbs-ups holds fewest at-risk fists."""
    missed = np.array([[h.image[c] for c in CUES] for h in misses])
    risky = np.array([[h.image[c] for c in CUES] for h in fists]).reshape(-1, len(CUES))
    best = (len(fists) + 1, "")
    for count in (1, 2):
        for chosen in itertools.combinations(range(len(CUES)), count):
            for signs in itertools.product((1.0, -1.0), repeat=count):
                s, columns = np.array(signs), list(chosen)
                bound = (missed[:, columns] * s).min(axis=0)
                inside = int(np.all(risky[:, columns] * s >= bound, axis=1).sum())
                name = " and ".join(
                    f"{CUES[c]} {'>=' if sign > 0 else '<='} {b * sign:.2f}"
                    for c, sign, b in zip(chosen, signs, bound, strict=True)
                )
                best = min(best, (inside, name))
    return best


def read_as_thumbs(fists: list[Hand]) -> list[Hand]:
    """The fists the shipped recogniser reads as a thumbs pose."""
    return [h for h in fists if h.read_as in (Pose.THUMBS_UP.value, Pose.THUMBS_DOWN.value)]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "folders", type=Path, nargs="+", help="folders of OWNER__REPO.csv fork rows (kazuhito_forks.py)"
    )
    add_goal_arguments(parser)
    args = parser.parse_args(argv)
    stop_without_shared_data("thumb_cues")
    judge = Judge("thumb_cues", args.goal)
    try:
        hands = fork_hands(args.folders)
    except forks.ForkDataError as exc:
        print(f"thumb_cues: {exc}", file=sys.stderr)
        return 2
    misses = [h for h in hands if h.group.startswith("fork thumbs_up read") and " read right " not in h.group]
    hands += shared_hands()
    print_table(hands, world=False)
    print_table(hands, world=True)
    fists = [h for h in hands if h.is_fist and h.at_risk]
    if misses:
        inside, candidate = fists_inside(misses, fists)
        print(
            f"\n{len(misses)} missed thumbs-ups, {len(fists)} at-risk fists; fewest fists inside ({inside}): {candidate}"
        )
    else:
        print(f"\nno fork thumbs-up is misread: nothing to separate ({len(fists)} at-risk fists)")
    print("(reported, not judged: a candidate holding no at-risk fist would be the bar for adding it)")
    every_fist = [h for h in hands if h.is_fist]
    thumbs = read_as_thumbs(every_fist)
    print(f"fists read as a thumbs pose: {len(thumbs)} of {len(every_fist)} ({sum(h.at_risk for h in thumbs)} at risk)")
    judge.at_most("fists_read_as_thumbs", len(thumbs) / max(len(every_fist), 1), FALSE_THUMBS_GOAL)
    return judge.verdict()


if __name__ == "__main__":
    raise SystemExit(main())
