"""Whether a profile's drift-sensing wobble (excitation.py) can reach a report cell's edge at a hover.

The wobble keeps the limits: at a hover it is capped at the velocity room and at its own acceleration ``A omega``
and jerk ``A omega^2`` (times its fades' factor) within ``LIMIT_SHARE`` of the limits, and it is dropped where that
cap is short of the edge (half a cell away). With the default limits that drops it at every hover above about 1.3 Hz
(the jerk of the steady wobble) and below about 0.2 Hz (the jerk of its fades, which grows as the frequency falls),
and the drift sensing silently degrades. The commands that fly a profile refuse one whose wobble a hover could
never fly; the figures are excitation.py's own (a check beside the profile's, made here: the profile may not import
the planner).
"""

from __future__ import annotations

import math

import numpy as np

from controller.errors import ProfileError
from controller.planning.excitation import EXCITED_AXES, FADE_S, LIMIT_SHARE, _fade_factor, edge_distance_mps
from controller.profile import ControlProfile, LimitsProfile, Profile, field_origin

AXIS_NAMES = ("right", "forward")  # the excited axes, as the limits' triples order them
MAX_EXCITATION_HZ = 5.0  # control.excitation_hz's bound: the frequencies offered are searched up to it
FREQUENCY_STEP_HZ = 0.01  # ... on this grid


def hover_edge_mps() -> float:
    """How far a hover's speed (0) lies from its report cell's edge: what the wobble must reach."""
    return float(edge_distance_mps(np.zeros(1))[0])


def hover_reach_mps(
    limits: LimitsProfile, control: ControlProfile, axis: int, excitation_hz: float
) -> dict[str, float]:
    """The largest wobble amplitude a hover may fly on ``axis`` at ``excitation_hz``, per limit that caps it (keyed
    by the limit's profile key), as excitation.py caps it."""
    omega = 2.0 * math.pi * excitation_hz
    dt_s = 1.0 / control.rate_hz  # the plans' sample time
    fades = _fade_factor(omega, dt_s, max(round(FADE_S / dt_s), 1))
    return {
        "limits.max_velocity_mps": LIMIT_SHARE * limits.max_velocity_mps[axis],
        "limits.max_acceleration_mps2": LIMIT_SHARE * limits.max_acceleration_mps2[axis] / omega,
        "limits.max_jerk_mps3": LIMIT_SHARE * limits.max_jerk_mps3[axis] / (fades * omega**2),
    }


def _reaches(limits: LimitsProfile, control: ControlProfile, excitation_hz: float) -> bool:
    """Whether a hover's wobble reaches the edge on every excited axis at ``excitation_hz``."""
    edge_mps = hover_edge_mps()
    return all(
        min(hover_reach_mps(limits, control, axis, excitation_hz).values()) >= edge_mps for axis in range(EXCITED_AXES)
    )


def working_frequencies_hz(limits: LimitsProfile, control: ControlProfile) -> list[float]:
    """The frequencies on a ``FREQUENCY_STEP_HZ`` grid up to ``MAX_EXCITATION_HZ`` at which a hover's wobble reaches
    the edge on every excited axis (empty when none does)."""
    steps = round(MAX_EXCITATION_HZ / FREQUENCY_STEP_HZ)
    grid = [round(step * FREQUENCY_STEP_HZ, 6) for step in range(1, steps + 1)]
    return [hz for hz in grid if _reaches(limits, control, hz)]


def excitation_problem(profile: Profile) -> str | None:
    """Why a hover's wobble could not be flown within the profile's limits (the key, the limit that binds, the
    frequencies that work), or None when it can or the wobble is off."""
    limits, control = profile.limits, profile.control
    if control.excitation_max_mps <= 0.0:
        return None
    edge_mps = hover_edge_mps()
    for axis in range(EXCITED_AXES):
        reach = hover_reach_mps(limits, control, axis, control.excitation_hz)
        key, reach_mps = min(reach.items(), key=lambda item: item[1])
        if reach_mps >= edge_mps:
            continue
        limit = key.removeprefix("limits.")
        value = getattr(limits, limit)[axis]
        working = working_frequencies_hz(limits, control)
        cure = (
            f"set control.excitation_hz between {working[0]:g} and {working[-1]:g} Hz"
            if working
            else f"no frequency up to {MAX_EXCITATION_HZ:g} Hz reaches it within these limits: raise {key}"
        )
        fades = " (its fades' included)" if key == "limits.max_jerk_mps3" else ""
        return (
            f"control.excitation_hz {control.excitation_hz:g}: a hover's drift-sensing wobble cannot reach the report "
            f"cell's edge ({edge_mps:g} m/s) on the {AXIS_NAMES[axis]} axis: {key} {value:g}{fades} allows "
            f"{reach_mps:.3g} m/s of it, so it would never be flown; {cure}, or control.excitation_max_mps: 0 to turn "
            "the wobble off"
        )
    return None


def check_excitation(profile: Profile, label: str) -> None:
    """ProfileError (exit 2) naming ``label`` (the profile's file, or the variable that set the key) when
    ``excitation_problem`` finds one."""
    problem = excitation_problem(profile)
    if problem is not None:
        where = field_origin(("control", "excitation_hz"), label)
        raise ProfileError([f"{where}: {problem}"])
