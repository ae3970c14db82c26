"""Rebuild the shipped pose prior (controller/gestures/prior_mlp.json) from synthetic hands only.

    uv run python tools/train_gesture_prior.py            # ~45 s on one core; same seed, same file

Draws labelled hands from controller.gestures.synthetic_views (no recorded data of any kind), fits
a scikit-learn MLP on their canonical features, prints its accuracy on a further synthetic set of
another seed and writes the weights as JSON (numpy does the inference).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from controller.gestures.prior import PRIOR_PATH, PosePrior, canonical_features
from controller.gestures.synthetic_views import FAMILIES, HALF_BENT_SHARE, sample_views


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--samples", type=int, default=60000, help="synthetic training hands")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--hidden", default="64,64", help="hidden layer sizes")
    parser.add_argument("--half-bent-share", type=float, default=HALF_BENT_SHARE,
                        help="share of the 'other' hands that are a main pattern with one finger half bent")  # fmt: skip
    parser.add_argument("--out", type=Path, default=PRIOR_PATH)
    args = parser.parse_args()
    from sklearn.neural_network import MLPClassifier

    families, points = sample_views(args.samples, args.seed, args.half_bent_share)
    x = np.array([canonical_features(p) for p in points])
    y = np.array([FAMILIES.index(f) for f in families])
    mean, scale = x.mean(axis=0), np.maximum(x.std(axis=0), 1e-9)
    hidden = tuple(int(v) for v in args.hidden.split(","))
    classifier = MLPClassifier(hidden, alpha=1e-3, max_iter=80, early_stopping=True, random_state=args.seed)
    classifier.fit((x - mean) / scale, y)
    prior = PosePrior(
        tuple(FAMILIES[k] for k in classifier.classes_),
        mean,
        scale,
        tuple(np.array(w) for w in classifier.coefs_),
        tuple(np.array(b) for b in classifier.intercepts_),
    )
    test_families, test_points = sample_views(10000, args.seed + 1)
    right = sum(
        max((p := prior.probabilities(q)), key=lambda k: p[k]) == f
        for f, q in zip(test_families, test_points, strict=True)
    )
    accuracy = right / len(test_families)
    about = {
        "trained_on": "controller.gestures.synthetic_views only (no recorded data)",
        "samples": args.samples,
        "seed": args.seed,
        "hidden": list(hidden),
        "half_bent_share": args.half_bent_share,
        "synthetic_test_accuracy": round(accuracy, 4),
    }
    args.out.write_text(json.dumps(prior.to_json(about)), encoding="utf-8")
    print(f"synthetic test accuracy {accuracy:.4f} (10000 hands, seed {args.seed + 1}); wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
