"""Strangers' hands: the shipped recogniser on keypoint.csv rows of public Kazuhito00 forks (docs/gesture-eval.md).

    uv run python tools/bench/kazuhito_forks.py /tmp/forks              # every fork's CSV in the folder
    uv run python tools/bench/kazuhito_forks.py /tmp/forks --draw /tmp/forks-misses --verbose

About 680 public forks of Kazuhito00's hand-gesture-recognition-using-mediapipe keep
``model/keypoint_classifier/keypoint.csv``: MediaPipe's 21 landmarks of their authors' own hands (2-D,
relative to the wrist, scaled by the largest absolute value; one row = class id, 42 numbers) and the
class names in ``keypoint_classifier_label.csv``. Nobody here made them, so they measure the
recogniser on hands it was not tuned on. The rows are read as tools/bench/gestures.py reads
Kazuhito00's own file (un-mirrored, classified as 2-D points).

The folder holds one CSV per fork, named ``OWNER__REPO.csv`` (rows as in keypoint.csv; fetched rows
stay out of the repository). The mapping file (default: kazuhito_forks.yaml beside this script) gives
each fork's label names in order and which name is which of our poses; rows of a label it does not
map are skipped. A ``point`` label counts any ``point_*`` reading as right.

Goals (judged, exit 1 on a miss; tools/bench/goals.py): issue 17's held-out-photo goals applied to this
stand-in: pose right >= 0.95 in every fork, >= 0.97 over all rows. Exit 2 on unreadable input.
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # gesture_figures.py, one folder up
sys.path.insert(0, str(Path(__file__).resolve().parent))

from gesture_figures import draw_skeleton
from gestures import flat_hand, kazuhito_points
from goals import Judge, add_goal_arguments

from controller.errors import unreadable
from controller.gestures.evaluate import Evaluation, evaluate, report_text
from controller.gestures.poses import DEFAULT_RECOGNIZER, PoseRecognizer
from controller.messages import FloatArray, Pose
from controller.report.plots import save_figure

MAPPING = Path(__file__).with_name("kazuhito_forks.yaml")
POINT = "point"  # a mapped pose: any point_* reading is right
MAPPABLE = {POINT, *(p.value for p in Pose if not p.value.startswith("point_") and p is not Pose.NONE)}
ROW_FIELDS = 1 + 42


class ForkDataError(ValueError):
    """A mapping or fork CSV that cannot be read; the message names the file, the line and the fix."""


@dataclass(frozen=True)
class ForkLabels:
    """One fork's class names in label-file order and the pose each mapped name stands for."""

    repo: str
    labels: tuple[str, ...]
    poses: dict[str, str]


@dataclass(frozen=True)
class Reading:
    """One row: where it came from, what its label says, and what the recogniser read."""

    repo: str
    line: int
    truth: str
    predicted: str
    points: FloatArray


def load_mapping(path: Path) -> dict[str, ForkLabels]:
    """The mapping file's forks by ``owner/repo``; a clear ForkDataError for anything malformed."""
    try:
        document = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise ForkDataError(f"{path}: cannot read the mapping file ({unreadable(path, exc)})") from exc
    except yaml.YAMLError as exc:
        raise ForkDataError(f"{path}: not YAML ({exc})") from exc
    forks = document.get("forks") if isinstance(document, dict) else None
    if not isinstance(forks, dict) or not forks:
        raise ForkDataError(f"{path}: wants a 'forks:' mapping of owner/repo to labels and poses")
    mapping = {}
    for repo, entry in forks.items():
        labels = entry.get("labels") if isinstance(entry, dict) else None
        poses = entry.get("poses") if isinstance(entry, dict) else None
        if not isinstance(labels, list) or not isinstance(poses, dict):
            raise ForkDataError(f"{path}: fork {repo!r} wants 'labels: [...]' and 'poses: {{label: pose}}'")
        labels = [str(label) for label in labels]
        for label, pose in poses.items():
            if str(label) not in labels:
                raise ForkDataError(f"{path}: fork {repo!r} maps {label!r}, which is not among its labels {labels}")
            if not isinstance(pose, str) or pose not in MAPPABLE:
                raise ForkDataError(
                    f"{path}: fork {repo!r} maps {label!r} to {pose!r}; use one of {', '.join(sorted(MAPPABLE))}"
                )
        mapping[str(repo)] = ForkLabels(str(repo), tuple(labels), {str(k): str(v) for k, v in poses.items()})
    return mapping


def fork_repo(csv_path: Path) -> str:
    """``OWNER__REPO.csv`` -> ``OWNER/REPO``."""
    owner, sep, name = csv_path.stem.partition("__")
    if not sep or not owner or not name:
        raise ForkDataError(f"{csv_path}: name the file OWNER__REPO.csv (the fork's owner, two underscores, its name)")
    return f"{owner}/{name}"


def read_fork_rows(csv_path: Path, fork: ForkLabels) -> list[tuple[int, str, FloatArray]]:
    """(line, mapped pose, 21 un-mirrored points) for each row of a mapped label; other labels' rows skipped."""
    rows = []
    try:
        lines = csv_path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise ForkDataError(f"{csv_path}: cannot read it as text ({unreadable(csv_path, exc)})") from exc
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        fields = line.split(",")
        if len(fields) != ROW_FIELDS:
            raise ForkDataError(
                f"{csv_path}:{number}: {len(fields)} fields; a keypoint.csv row is a class id and 42 numbers"
            )
        try:
            values = np.array([float(v) for v in fields])
        except ValueError as exc:
            raise ForkDataError(f"{csv_path}:{number}: not a number ({exc})") from exc
        if not np.all(np.isfinite(values)):
            raise ForkDataError(f"{csv_path}:{number}: a value is not finite (nan or inf); a row is 43 plain numbers")
        class_id = int(values[0])
        if class_id != values[0] or not 0 <= class_id < len(fork.labels):
            raise ForkDataError(
                f"{csv_path}:{number}: class id {fields[0]!r} is not one of the {len(fork.labels)} labels of "
                f"{fork.repo} in the mapping file (0-{len(fork.labels) - 1})"
            )
        pose = fork.poses.get(fork.labels[class_id])
        if pose is not None:
            rows.append((number, pose, kazuhito_points(values)))
    return rows


def reading_group(pose: str, truth: str) -> str:
    """A reading in the mapping's terms: any point_* is ``point`` where the label is ``point``."""
    return POINT if truth == POINT and pose.startswith("point_") else pose


def read_folder(folder: Path, mapping: dict[str, ForkLabels], recognizer: PoseRecognizer) -> list[Reading]:
    """Every mapped row of every ``OWNER__REPO.csv`` in ``folder``, classified."""
    if not folder.is_dir():
        raise ForkDataError(f"{folder}: not a folder; give the folder that holds the OWNER__REPO.csv files")
    paths = sorted(folder.glob("*.csv"))
    if not paths:
        raise ForkDataError(f"{folder}: no OWNER__REPO.csv files to read")
    readings = []
    for path in paths:
        repo = fork_repo(path)
        if repo not in mapping:
            raise ForkDataError(f"{path}: {repo} is not in the mapping file; add its labels and poses there")
        for line, truth, points in read_fork_rows(path, mapping[repo]):
            hand = flat_hand(points)
            pose = recognizer.classify(hand, 1, 1).pose.value
            readings.append(Reading(repo, line, truth, reading_group(pose, truth), points))
    return readings


def score(readings: list[Reading]) -> Evaluation:
    return evaluate(
        [r.truth for r in readings], [r.predicted for r in readings], [f"{r.repo}:{r.line}" for r in readings]
    )


def save_rows_png(rows: list[Reading], path: Path, title: str, recognizer: PoseRecognizer, count: int = 8) -> None:
    """Up to ``count`` of ``rows``, evenly spaced (no choosing by eye), each drawn as read (extended fingers thick)."""
    shown = [rows[i] for i in np.linspace(0, len(rows) - 1, min(count, len(rows))).astype(int)]
    fig, axes = plt.subplots(1, len(shown), figsize=(1.8 * len(shown), 2.3), squeeze=False)
    for ax, r in zip(axes[0], shown, strict=True):
        hand = flat_hand(r.points)
        fingers = recognizer.classify(hand, 1, 1).fingers
        if fingers is not None:
            draw_skeleton(ax, r.points, fingers)
        ax.set_title(f"{r.repo.split('/')[0][:14]}:{r.line}\nread {r.predicted}", fontsize=7)
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    save_figure(fig, path, dpi=80)


def draw_labels(readings: list[Reading], folder: Path, recognizer: PoseRecognizer) -> list[Path]:
    """For each label pose, a sample of its rows (to check the label means the pose) and of its misses."""
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for truth in sorted({r.truth for r in readings}):
        rows = [r for r in readings if r.truth == truth]
        misses = [r for r in rows if r.predicted != truth]
        for name, chosen in (("rows", rows), ("misses", misses)):
            if chosen:
                path = folder / f"{name}-{truth}.png"
                save_rows_png(chosen, path, f"labelled {truth}: {name} ({len(chosen)})", recognizer)
                written.append(path)
    return written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="a folder of OWNER__REPO.csv files (rows as in keypoint.csv)")
    parser.add_argument("--mapping", type=Path, default=MAPPING, help="label -> pose per fork (YAML)")
    parser.add_argument(
        "--draw",
        type=Path,
        default=None,
        metavar="DIR",
        help="draw a sample of each label's rows and of its misses here",
    )
    parser.add_argument("--verbose", action="store_true", help="list every miss")
    add_goal_arguments(parser)
    args = parser.parse_args(argv)
    judge = Judge("kazuhito_forks", args.goal)
    if args.draw is not None and args.draw.exists() and not args.draw.is_dir():
        print(f"kazuhito_forks: --draw {args.draw}: not a folder; give a folder for the drawings", file=sys.stderr)
        return 2
    try:
        readings = read_folder(args.folder, load_mapping(args.mapping), DEFAULT_RECOGNIZER)
    except ForkDataError as exc:
        print(f"kazuhito_forks: {exc}", file=sys.stderr)
        return 2
    if not readings:
        print(f"kazuhito_forks: no row of {args.folder} has a label the mapping maps to a pose", file=sys.stderr)
        return 2
    max_mistakes = 10_000 if args.verbose else 0
    for repo in sorted({r.repo for r in readings}):
        result = score([r for r in readings if r.repo == repo])
        print(report_text(result, f"{repo}: {result.total} rows", max_mistakes=max_mistakes), end="\n\n")
    overall = score(readings)
    print(report_text(overall, f"all forks: {overall.total} rows", max_mistakes=0))
    misses = Counter((r.truth, r.predicted) for r in readings if r.truth != r.predicted)
    print("misses by label: " + (", ".join(f"{t} -> {p} {n}" for (t, p), n in misses.most_common()) or "none"))
    if args.draw:
        for path in draw_labels(readings, args.draw, DEFAULT_RECOGNIZER):
            print(f"drawn: {path}")
    for repo in sorted({r.repo for r in readings}):
        right = np.mean([r.truth == r.predicted for r in readings if r.repo == repo])
        judge.at_least(f"pose_right_{repo.replace('/', '__')}", float(right), 0.95)
    judge.at_least("pose_right_overall", overall.accuracy, 0.97)
    return judge.verdict()


if __name__ == "__main__":
    raise SystemExit(main())
