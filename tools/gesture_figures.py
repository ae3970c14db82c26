"""Draw the pose pictures of docs/gestures.md: one landmark skeleton per pose, as the camera sees it.

    uv run python tools/gesture_figures.py            # writes docs/figures/pose-<name>.png

Each picture is the textbook hand of controller.gestures.examples (a right hand, palm to the
camera, unmirrored camera view), read back by the shipped recogniser: the title gives the pose it
reads and the command the default profile maps it to, extended fingers are drawn thick.
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from controller.gestures.examples import EXAMPLES, example_image_points
from controller.gestures.geometry import BONES, FINGERS
from controller.gestures.poses import classify_hand
from controller.messages import FingerStates, FloatArray, HandObservation, Pose, frozen_array
from controller.profile import GesturesProfile
from controller.report.plots import save_figure

OUT = Path(__file__).resolve().parent.parent / "docs" / "figures"
COLOURS = {"thumb": "#d62728", "index": "#2ca02c", "middle": "#1f77b4", "ring": "#9467bd", "pinky": "#17becf"}


def draw_skeleton(ax: Axes, points: FloatArray, fingers: FingerStates) -> None:
    """One hand's landmark skeleton in image coordinates (y down), extended fingers drawn thick."""
    palm = [(a, b) for a, b in BONES if (a in (0, 5, 9, 13) and b in (5, 9, 13, 17)) or (a, b) == (0, 17)]
    for a, b in palm:
        ax.plot(points[[a, b], 0], points[[a, b], 1], color="0.45", lw=1.5)
    for name, chain in FINGERS.items():
        base = 0 if name == "thumb" else chain[0]
        joints = [base, *chain] if name == "thumb" else list(chain)
        width = 3.2 if getattr(fingers, name) else 1.2
        ax.plot(points[joints, 0], points[joints, 1], "-o", color=COLOURS[name], lw=width, ms=2.5)
    ax.plot(*points[0, :2], "ks", ms=4)
    ax.set_aspect("equal")
    ax.invert_yaxis()  # image y points down
    ax.axis("off")


def draw(pose: Pose, path: Path) -> Pose:
    """Draw one pose's skeleton to ``path``; returns the pose the recogniser reads from it."""
    points = example_image_points(pose)
    span = float(np.ptp(points, axis=0).max())
    # As a 1x1-"pixel" image: shape is all the recogniser uses.
    image = np.column_stack((points / span, np.zeros(len(points))))
    estimate = classify_hand(HandObservation("Right", 1.0, frozen_array(image)), 1, 1)
    command = GesturesProfile().command_map.get(estimate.pose)
    fig, ax = plt.subplots(figsize=(2.0, 2.3))
    draw_skeleton(ax, points, estimate.fingers)
    ax.set_title(f"{estimate.pose.value}\n-> {command.value if command else '(no command)'}", fontsize=8)
    fig.tight_layout(pad=0.2)
    save_figure(fig, path, dpi=80)
    return estimate.pose


def main() -> int:
    OUT.mkdir(parents=True, exist_ok=True)
    wrong = []
    for pose in EXAMPLES:
        read = draw(pose, OUT / f"pose-{pose.value}.png")
        if read != pose:
            wrong.append(f"{pose.value} read as {read.value}")
        print(f"{OUT / f'pose-{pose.value}.png'}: {read.value}")
    if wrong:
        print("recogniser disagrees with the textbook hands: " + "; ".join(wrong), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
