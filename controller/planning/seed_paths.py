"""The source thesis's captured trajectories (../shared/data/trajectories/seed-thesis/*_data.csv) as camera-frame paths.

Each file is 8 rows x N samples: x, y (depth), z, roll, yaw, pitch, cumulative time (s), speed,
already smoothed and resampled by the seed. Our reading (the thesis plots "x the camera width, z the
camera height, y the depth"):
- camera x = row 0: the image's horizontal coordinate, normalised (the seed divided it by the aspect
  ratio), growing to the right of the unmirrored image;
- camera y = row 2: the image's vertical coordinate, normalised, growing downward as MediaPipe's;
- camera z = row 1: the seed's depth, a difference of hand sizes (reference minus current), so it
  grows as the hand gets smaller, i.e. farther from the camera; not metric;
- time = row 6, seconds.
The units are the seed's own (about 0..1 of the image; 0..100 after its x100), not metres: the
planner rescales every path to the profile's target size anyway, so only the shape and timing
matter. Repeated or decreasing time stamps are dropped.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from controller.errors import UsageError
from controller.messages import Trajectory, frozen_array

_SEED_HINT = "give one of the seed thesis's data.csv files: 8 rows of numbers, one column per sample"

# The thesis's four captured motions as ../shared/data/trajectories/seed-thesis holds them.
SEED_THESIS_FILES = (
    "10_original.csv",
    "data_trajectory_1_data.csv",
    "data_trajectory_2_data.csv",
    "data_trajectory_3_data.csv",
)


def load_seed_trajectory(path: str | Path) -> Trajectory:
    """One seed CSV as a camera-frame Trajectory (seed units, see the module doc)."""
    file = Path(path)
    try:
        rows = np.loadtxt(file, delimiter=",", ndmin=2)
    except (OSError, ValueError) as exc:
        raise UsageError(f"{file}: not a readable seed trajectory CSV: {exc}", _SEED_HINT) from None
    if rows.shape[0] != 8 or rows.shape[1] < 2:
        raise UsageError(
            f"{file}: expected 8 rows (x, y, z, roll, yaw, pitch, time, speed), got {rows.shape[0]}", _SEED_HINT
        )
    t_s = rows[6]
    keep = np.concatenate([[True], np.diff(t_s) > 0])
    keep &= np.maximum.accumulate(t_s) == t_s
    camera = np.column_stack([rows[0], rows[2], rows[1]])[keep]
    return Trajectory(t_s=frozen_array(t_s[keep], (-1,)), position_m=frozen_array(camera, (-1, 3)), frame="camera")
