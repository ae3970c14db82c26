"""Trajectory files (TRAJ.json): the smoothed path a plan is made from, with its raw samples."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from controller.errors import UsageError
from controller.jsonfile import check_format, read_json_file, write_json_file
from controller.messages import Trajectory, frozen_array

FORMAT_NAME = "handpilot-trajectory"
FORMAT_VERSION = 1
MAKE_TRAJECTORY_HINT = "make one with `handpilot trajectory REC --out TRAJ.json`"


def trajectory_to_json(trajectory: Trajectory, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    return {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "frame": trajectory.frame,
        "t_s": trajectory.t_s.tolist(),
        "position_m": trajectory.position_m.tolist(),
        "normal": None if trajectory.normal is None else trajectory.normal.tolist(),
        **(extra or {}),
    }


def save_trajectory(path: str | Path, trajectory: Trajectory, extra: dict[str, Any] | None = None) -> None:
    write_json_file(path, trajectory_to_json(trajectory, extra))


MAX_COORDINATE_M = 100.0  # a hand's path in the camera frame is within a few metres
MAX_DURATION_S = 3600.0


def trajectory_from_json(data: Any, label: str = "trajectory") -> Trajectory:
    data = check_format(data, FORMAT_NAME, FORMAT_VERSION, label, "trajectory", MAKE_TRAJECTORY_HINT)
    try:
        t_s = np.asarray(data["t_s"], dtype=np.float64)
        position = np.asarray(data["position_m"], dtype=np.float64)
        normal = None if data.get("normal") is None else np.asarray(data["normal"], dtype=np.float64)
        trajectory = Trajectory(
            t_s=frozen_array(t_s, (-1,)),
            position_m=frozen_array(position, (-1, 3)),
            frame=str(data.get("frame", "camera")),
            normal=None if normal is None else frozen_array(normal, (-1, 3)),
        )
    except KeyError as exc:
        raise UsageError(f"{label}: malformed trajectory: no {exc} key", MAKE_TRAJECTORY_HINT) from None
    except (TypeError, ValueError) as exc:
        raise UsageError(f"{label}: malformed trajectory: {exc}", MAKE_TRAJECTORY_HINT) from None
    if len(t_s) < 2 or not np.all(np.diff(t_s) > 0) or not np.all(np.isfinite(position)):
        raise UsageError(
            f"{label}: a trajectory needs at least 2 samples with increasing times and finite positions",
            MAKE_TRAJECTORY_HINT,
        )
    if not np.all(np.isfinite(t_s)) or np.abs(position).max() > MAX_COORDINATE_M or t_s[-1] - t_s[0] > MAX_DURATION_S:
        raise UsageError(
            f"{label}: a coordinate beyond {MAX_COORDINATE_M:g} m or a duration beyond {MAX_DURATION_S:g} s: "
            "no hand drew that",
            MAKE_TRAJECTORY_HINT,
        )
    return trajectory


def load_trajectory(path: str | Path, *, metric: bool = False) -> Trajectory:
    """The trajectory in ``path``; ``metric``: refused (UsageError) when its summary says the seed method made it.

    ``trajectory --method seed`` writes x and y in image widths and depth in image widths of the hand's size
    change: no unit at all, let alone metres; a planner given it flew it as metres without a word (R2's M7).
    """
    data = read_json_file(path, "trajectory", MAKE_TRAJECTORY_HINT)
    trajectory = trajectory_from_json(data, str(path))
    summary = data.get("summary") if isinstance(data, dict) else None
    method = summary.get("method") if isinstance(summary, dict) else None
    if metric and method == "seed":
        raise UsageError(
            f"{path}: made by `trajectory --method seed`: its x and y are in image widths and its depth is the"
            " hand's size change, not metres, and this needs metres",
            "make it with the default method: handpilot trajectory REC.jsonl --out TRAJ.json (--method pnp)",
        )
    return trajectory
