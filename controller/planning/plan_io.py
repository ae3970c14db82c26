"""Flight plan files (PLAN.json): every control period's position, velocity and acceleration, drone frame."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from controller.errors import UsageError
from controller.jsonfile import check_format, read_json_file, write_json_file
from controller.messages import FlightPlan, frozen_array

FORMAT_NAME = "handpilot-plan"
FORMAT_VERSION = 1
MAKE_PLAN_HINT = "make one with `handpilot plan TRAJ.json --out PLAN.json`"
PLAN_FRAME = "drone"  # the one frame a plan is flown in: right, forward, up from the takeoff point
START_TIME_TOLERANCE_S = 1e-4  # t_s[0] this close to 0 (a plan's times are rounded when saved)


def plan_to_json(plan: FlightPlan, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    return {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "frame": PLAN_FRAME,
        "dt_s": plan.dt_s,
        "scale": plan.scale,
        "notes": list(plan.notes),
        "t_s": np.round(plan.t_s, 6).tolist(),
        "position_m": np.round(plan.position_m, 6).tolist(),
        "velocity_mps": np.round(plan.velocity_mps, 6).tolist(),
        "acceleration_mps2": np.round(plan.acceleration_mps2, 6).tolist(),
        **(extra or {}),
    }


def save_plan(path: str | Path, plan: FlightPlan, extra: dict[str, Any] | None = None) -> None:
    write_json_file(path, plan_to_json(plan, extra))


def plan_from_json(data: Any, label: str = "plan") -> FlightPlan:
    data = check_format(data, FORMAT_NAME, FORMAT_VERSION, label, "flight plan", MAKE_PLAN_HINT)
    frame = data.get("frame", PLAN_FRAME)
    if frame != PLAN_FRAME:  # a "camera" plan flown as the drone's axes would fly another path
        raise UsageError(
            f"{label}: a flight plan in frame {frame!r}; handpilot flies plans in the {PLAN_FRAME!r} frame only"
            " (right, forward, up from the takeoff point)",
            f"a camera-frame path is a trajectory: {MAKE_PLAN_HINT}",
        )
    try:
        t_s = frozen_array(data["t_s"], (-1,))
        n = len(t_s)
        plan = FlightPlan(
            dt_s=float(data["dt_s"]),
            t_s=t_s,
            position_m=frozen_array(data["position_m"], (n, 3)),
            velocity_mps=frozen_array(data["velocity_mps"], (n, 3)),
            acceleration_mps2=frozen_array(data["acceleration_mps2"], (n, 3)),
            scale=float(data.get("scale", 1.0)),
            notes=tuple(str(note) for note in data.get("notes", [])),
        )
    except KeyError as exc:
        raise UsageError(f"{label}: malformed flight plan: no {exc} key", MAKE_PLAN_HINT) from None
    except (TypeError, ValueError) as exc:
        raise UsageError(f"{label}: malformed flight plan: {exc}", MAKE_PLAN_HINT) from None
    arrays = (plan.t_s, plan.position_m, plan.velocity_mps, plan.acceleration_mps2)
    if n < 2 or plan.dt_s <= 0 or not all(np.all(np.isfinite(a)) for a in arrays):
        raise UsageError(f"{label}: a flight plan needs at least 2 finite samples and a positive dt_s", MAKE_PLAN_HINT)
    if not np.allclose(np.diff(plan.t_s), plan.dt_s, atol=1e-4):
        raise UsageError(f"{label}: samples must be exactly dt_s = {plan.dt_s:g} s apart", MAKE_PLAN_HINT)
    if abs(plan.t_s[0]) > START_TIME_TOLERANCE_S:  # the tracker's clock counts from the plan's first sample at 0
        raise UsageError(f"{label}: t_s must start at 0 (it starts at {plan.t_s[0]:g} s)", MAKE_PLAN_HINT)
    return plan


def load_plan(path: str | Path) -> FlightPlan:
    data = read_json_file(path, "flight plan", MAKE_PLAN_HINT)
    return plan_from_json(data, str(path))
