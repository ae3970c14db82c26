"""How well can a model *trained on* Kazuhito00 keypoint.csv do on rows it has not seen? (docs/gesture-eval.md)

    uv run python tools/bench/kazuhito_ceiling.py      # ~40 s on one core

The issue asks for >= 0.97 per class on this file with no training on it. This measures what
training on it buys, as a yardstick for that target: the MLP of ``handpilot gestures train``
(scikit-learn) on two feature sets, the seed's 42 (position and size removed, rotation kept) and
the shipped prior's canonical ones (also roll and mirror image removed), 10-fold cross-validated
two ways:
- random folds: rows drawn at random, so the neighbours of a test row (consecutive frames of the
  same recording, nearly identical) are in the training set;
- contiguous blocks: each class cut into 10 runs of consecutive rows, one run held out at a time,
  so whole stretches of recording are unseen: the closer stand-in for a new session or person.
Also scored: the rows whose index is straight yet turned back over the palm (the big group the
shipped recogniser reads as fists; tools/bench/gestures.py counts and draws them). Nothing is
saved; no model from this goes anywhere near the shipped recogniser.

Goals (judged, exit 1 on a miss; tools/bench/goals.py): the issue's >= 0.97 recall per class, for every
feature set and fold scheme (what a model trained on the file reaches, as a yardstick).
"""

from __future__ import annotations

import argparse
import itertools
import sys

import numpy as np
from gestures import KAZUHITO, KAZUHITO_CLASSES, index_turned_back, kazuhito_points
from goals import Judge, add_goal_arguments

from controller.gestures.features import features_from_points
from controller.gestures.model import train_model
from controller.gestures.prior import canonical_features
from controller.messages import Pose
from controller.shared_data import shared_data_missing

FOLDS = 10
CLASS_POSES = (Pose.OPEN_PALM, Pose.FIST, Pose.POINT_UP)  # open, close, pointer


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_goal_arguments(parser)
    judge = Judge("kazuhito_ceiling", parser.parse_args().goal)
    missing = shared_data_missing(KAZUHITO)
    if missing:
        print(missing, file=sys.stderr)
        return 2
    data = np.loadtxt(KAZUHITO, delimiter=",")
    labels = data[:, 0].astype(int)
    points = [kazuhito_points(row) for row in data]
    feature_sets = {
        "seed features": np.array([features_from_points(p) for p in points]),
        "canonical features": np.array([canonical_features(p) for p in points]),
    }
    turned_back = np.array([index_turned_back(p) for p in points])
    random_folds = np.random.default_rng(0).integers(0, FOLDS, len(labels))
    block_folds = np.zeros(len(labels), dtype=int)
    for label in KAZUHITO_CLASSES:
        rows = np.flatnonzero(labels == label)
        block_folds[rows] = np.arange(len(rows)) * FOLDS // len(rows)
    for (features_name, features), (folds_name, folds) in itertools.product(
        feature_sets.items(), (("random folds", random_folds), ("contiguous blocks", block_folds))
    ):
        name = f"{features_name}, {folds_name}"
        right = np.zeros(len(labels), dtype=bool)
        for fold in range(FOLDS):
            train = folds != fold
            model = train_model(features[train], [CLASS_POSES[k] for k in labels[train]], (64, 32), seed=fold)
            predicted, _ = model.predict(features[~train])
            right[~train] = [p == CLASS_POSES[k] for p, k in zip(predicted, labels[~train], strict=True)]
            print(f"\r{name}: fold {fold + 1}/{FOLDS}", end="", file=sys.stderr, flush=True)
        print(file=sys.stderr)
        recalls = ", ".join(f"{KAZUHITO_CLASSES[k]} {right[labels == k].mean():.3f}" for k in KAZUHITO_CLASSES)
        turned = ", ".join(
            f"{KAZUHITO_CLASSES[k]} {right[(labels == k) & turned_back].mean():.3f} of {((labels == k) & turned_back).sum()}"
            for k in (1, 2)
        )
        print(f"trained on the file, {name}: {recalls}; turned-back rows: {turned}")
        tag = name.replace(" features, ", "_").replace(" ", "_")
        for k in KAZUHITO_CLASSES:
            judge.at_least(f"recall_{tag}_{KAZUHITO_CLASSES[k]}", float(right[labels == k].mean()), 0.97)
    return judge.verdict()


if __name__ == "__main__":
    raise SystemExit(main())
