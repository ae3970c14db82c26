"""Scoring a recogniser against labels: per-class precision/recall/F1, the confusion matrix, the misses.

Labels and predictions are plain strings, so a data set's own classes can be scored as they are
(e.g. a "pointer" class against any ``point_*`` pose, by mapping predictions before scoring).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from controller.report.plots import save_figure


@dataclass(frozen=True)
class ClassScore:
    """One class's precision, recall and F1, and how many items truly belong to it."""

    name: str
    precision: float
    recall: float
    f1: float
    support: int


@dataclass(frozen=True)
class Evaluation:
    """Scores of one run: ``confusion[i, j]`` counts items of true class i predicted as class j."""

    classes: tuple[str, ...]
    confusion: NDArray[np.int64]
    scores: tuple[ClassScore, ...]
    mistakes: tuple[tuple[str, str, str], ...]  # (item, truth, prediction)

    @property
    def total(self) -> int:
        return int(self.confusion.sum())

    @property
    def accuracy(self) -> float:
        return float(np.trace(self.confusion)) / self.total if self.total else 0.0

    def recall_of(self, name: str) -> float:
        """The recall of class ``name`` (the fraction of its items predicted right)."""
        return next(s.recall for s in self.scores if s.name == name)


def evaluate(truth: Sequence[str], predicted: Sequence[str], items: Sequence[str] | None = None) -> Evaluation:
    """Score ``predicted`` against ``truth`` (same length); ``items`` name the rows in the mistake list."""
    if len(truth) != len(predicted):
        raise ValueError("truth and predictions differ in length")
    names = items if items is not None else [str(i) for i in range(len(truth))]
    classes = tuple(dict.fromkeys([*sorted(set(truth)), *sorted(set(predicted) - set(truth))]))
    index = {c: i for i, c in enumerate(classes)}
    confusion = np.zeros((len(classes), len(classes)), dtype=np.int64)
    for t, p in zip(truth, predicted, strict=True):
        confusion[index[t], index[p]] += 1
    scores = []
    for c, i in index.items():
        tp = int(confusion[i, i])
        predicted_count = int(confusion[:, i].sum())
        support = int(confusion[i, :].sum())
        precision = tp / predicted_count if predicted_count else 0.0
        recall = tp / support if support else 0.0
        f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
        scores.append(ClassScore(c, precision, recall, f1, support))
    mistakes = tuple((n, t, p) for n, t, p in zip(names, truth, predicted, strict=True) if t != p)
    return Evaluation(classes, confusion, tuple(scores), mistakes)


def counted(number: int, noun: str) -> str:
    """``number`` and ``noun``, plural but for one: "1 item", "2 items", "0 rows"."""
    return f"{number} {noun}" if number == 1 else f"{number} {noun}s"


def report_text(result: Evaluation, title: str = "", max_mistakes: int = 50) -> str:
    """A plain-text report: accuracy, the per-class table, the confusion matrix and the mistakes."""
    lines = [title] if title else []
    lines.append(f"{counted(result.total, 'item')}, accuracy {result.accuracy:.3f}")
    width = max(12, *(len(c) for c in result.classes))
    lines.append(f"{'class':<{width}} precision recall    f1  support")
    for s in result.scores:
        if s.support or s.precision:
            lines.append(f"{s.name:<{width}} {s.precision:9.3f} {s.recall:6.3f} {s.f1:5.3f} {s.support:8d}")
    lines.append("")
    lines.append("confusion matrix (rows: truth, columns: prediction)")
    short = [c[:11] for c in result.classes]
    lines.append(" " * width + " " + " ".join(f"{c:>11}" for c in short))
    for c, row in zip(result.classes, result.confusion, strict=True):
        if row.sum():
            lines.append(f"{c:<{width}} " + " ".join(f"{v:>11d}" for v in row))
    if result.mistakes:
        lines.append("")
        lines.append(f"mistakes ({len(result.mistakes)}; truth -> prediction):")
        lines.extend(f"  {n}: {t} -> {p}" for n, t, p in result.mistakes[:max_mistakes])
        if len(result.mistakes) > max_mistakes:
            lines.append(f"  ... and {len(result.mistakes) - max_mistakes} more")
    return "\n".join(lines)


def save_confusion_png(result: Evaluation, path: str | Path, title: str = "") -> None:
    """The confusion matrix as a small PNG (rows: truth, columns: prediction; row-normalised colour)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    truth_rows = [i for i, row in enumerate(result.confusion) if row.sum()]
    matrix = result.confusion[truth_rows]
    fractions = matrix / np.maximum(matrix.sum(axis=1, keepdims=True), 1)
    size = 1.2 + 0.45 * len(result.classes)
    fig, ax = plt.subplots(figsize=(size + 1.5, 0.45 * len(truth_rows) + 1.8))
    ax.imshow(fractions, cmap="Blues", vmin=0, vmax=1, aspect="auto")
    for r, row in enumerate(matrix):
        for c, value in enumerate(row):
            if value:
                ax.text(c, r, str(value), ha="center", va="center", fontsize=7,
                        color="white" if fractions[r, c] > 0.6 else "black")  # fmt: skip
    ax.set_xticks(range(len(result.classes)), result.classes, rotation=60, ha="right", fontsize=7)
    ax.set_yticks(range(len(truth_rows)), [result.classes[i] for i in truth_rows], fontsize=7)
    ax.set_xlabel("prediction")
    ax.set_ylabel("truth")
    ax.set_title(title or f"accuracy {result.accuracy:.3f}", fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=90)
