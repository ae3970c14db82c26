"""Whether a truth CSV belongs to a recording: `trajectory --truth` measures nothing against another one's.

Two tests, so that a truth from a different recording is refused (exit 2) rather than scored: a recording
`handpilot synth` made names its truth's fingerprint in the header (``extra.truth_sha256``), and any truth (a
measured one too) must span every frame the path is measured at, for past its ends it is only its last sample.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from controller.errors import UsageError
from controller.messages import FloatArray
from controller.perception.recording import RecordingHeader
from controller.sim.path_csv import path_sha256

_HINT = (
    "give the TRUTH.csv written with this recording (the same `handpilot synth` run's --truth), or leave --truth out"
)


def refuse_foreign_truth(
    recording: Path, header: RecordingHeader, truth_csv: Path, truth: tuple[FloatArray, FloatArray], t_s: FloatArray
) -> None:
    """UsageError naming both files unless ``truth`` is ``recording``'s: its fingerprint, and a span over ``t_s``.

    ``t_s``: the times the path is measured at against the truth (its drawing frames).
    """
    truth_t_s, truth_m = truth
    expected = header.extra.get("truth_sha256")
    if isinstance(expected, str) and expected != path_sha256(truth_t_s, truth_m):
        raise UsageError(
            f"--truth {truth_csv} is not the truth of {recording}: the recording was made with a truth of other "
            f"samples (sha256 {expected[:12]}..., this file's {path_sha256(truth_t_s, truth_m)[:12]}...)",
            _HINT,
        )
    if len(t_s) == 0:
        return
    slack_s = float(np.median(np.diff(truth_t_s)))  # within one truth sample of its ends
    first_s, last_s = float(np.min(t_s)), float(np.max(t_s))
    if first_s < truth_t_s[0] - slack_s or last_s > truth_t_s[-1] + slack_s:
        raise UsageError(
            f"--truth {truth_csv} does not span {recording}: it runs {truth_t_s[0]:.2f}-{truth_t_s[-1]:.2f} s, "
            f"the path is drawn {first_s:.2f}-{last_s:.2f} s",
            _HINT,
        )
