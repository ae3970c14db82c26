"""Whether a profile's drift-sensing wobble (excitation.py) can reach a report cell's edge at a hover.

The wobble keeps the limits: at a hover it is capped at the velocity room and at its own acceleration ``A omega``
and jerk ``A omega^2`` (times its fades' factor) within ``LIMIT_SHARE`` of the limits, and it is dropped where that
cap is short of the edge (half a cell away). With the default limits that drops it at every hover above about 1.3 Hz
(the jerk of the steady wobble) and below about 0.2 Hz (the jerk of its fades, which grows as the frequency falls,
and as the rate rises: at 1 Hz none fits past 56 Hz), and the drift sensing silently degrades. A
``control.excitation_max_mps`` short of the edge is flown short there (excitation.py caps it, it does not drop it):
it costs tracking and says nothing. The commands that fly a profile refuse one whose hover's wobble would say
nothing, naming the key at fault; the figures are excitation.py's own (a check beside the profile's, made here: the
profile may not import the planner).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from controller.errors import ProfileError
from controller.planning.excitation import EXCITED_AXES, FADE_S, LIMIT_SHARE, edge_distance_mps, fade_factor
from controller.profile import ControlProfile, LimitsProfile, Profile, field_origin

AXIS_NAMES = ("right", "forward")  # the excited axes, as the limits' triples order them
MAX_EXCITATION_HZ = 5.0  # control.excitation_hz's bound: the frequencies offered are searched up to it
FREQUENCY_STEP_HZ = 0.01  # ... on this grid
RATE_BOUNDS_HZ = (1, 100)  # control.rate_hz's bounds: the rates offered are searched within them, in whole Hz
DEFAULT_RATE_HZ = float(ControlProfile.model_fields["rate_hz"].default)
TURN_OFF = "control.excitation_max_mps: 0 to turn the wobble off"


class ExcitationProblem(NamedTuple):
    """Why a profile's wobble would say nothing at a hover: the key at fault (as ``section.field``) and the words."""

    key: str
    why: str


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
    fades = fade_factor(omega, dt_s, max(round(FADE_S / dt_s), 1))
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


def working_rates_hz(limits: LimitsProfile, control: ControlProfile) -> tuple[float, float] | None:
    """The run of whole rates about the default one at which a hover's wobble at ``control.excitation_hz`` reaches
    the edge on every excited axis (None when the default rate does not)."""

    def reaches(rate_hz: float) -> bool:
        return _reaches(limits, control.model_copy(update={"rate_hz": rate_hz}), control.excitation_hz)

    if not reaches(DEFAULT_RATE_HZ):
        return None
    low_hz = high_hz = round(DEFAULT_RATE_HZ)
    while low_hz > RATE_BOUNDS_HZ[0] and reaches(low_hz - 1):
        low_hz -= 1
    while high_hz < RATE_BOUNDS_HZ[1] and reaches(high_hz + 1):
        high_hz += 1
    return float(low_hz), float(high_hz)


def _runs(grid_hz: list[float], step_hz: float) -> str:
    """The grid's values as their unbroken runs: 'between 0.19 and 1.28 Hz' for one, 'at 0.55, 0.6-1.2 or 1.25 Hz'
    for several."""
    runs: list[list[float]] = []
    for hz in grid_hz:
        if runs and hz - runs[-1][-1] <= step_hz * 1.5:
            runs[-1].append(hz)
        else:
            runs.append([hz])
    if len(runs) == 1:
        return f"between {runs[0][0]:g} and {runs[0][-1]:g} Hz"
    words = [f"{run[0]:g}" if len(run) == 1 else f"{run[0]:g}-{run[-1]:g}" for run in runs]
    return f"at {', '.join(words[:-1])} or {words[-1]} Hz"


def _short_amplitude(control: ControlProfile) -> ExcitationProblem | None:
    """The wobble's most is short of a hover's edge: it would be flown short there, saying nothing."""
    edge_mps = hover_edge_mps()
    if control.excitation_max_mps >= edge_mps:
        return None
    return ExcitationProblem(
        "control.excitation_max_mps",
        f"control.excitation_max_mps {control.excitation_max_mps:g}: a hover's drift-sensing wobble of at most this "
        f"never reaches the report cell's edge ({edge_mps:g} m/s), so it would cost tracking and say nothing of the "
        f"drift; set it at least {edge_mps:g} m/s, or {TURN_OFF}",
    )


def excitation_problem(profile: Profile) -> ExcitationProblem | None:
    """Why a hover's wobble would say nothing within the profile (the key at fault, the limit that binds, the values
    that work), or None when it would not or the wobble is off."""
    limits, control = profile.limits, profile.control
    if control.excitation_max_mps <= 0.0:
        return None
    short = _short_amplitude(control)
    if short is not None:
        return short
    edge_mps = hover_edge_mps()
    for axis in range(EXCITED_AXES):
        reach = hover_reach_mps(limits, control, axis, control.excitation_hz)
        key, reach_mps = min(reach.items(), key=lambda item: item[1])
        if reach_mps >= edge_mps:
            continue
        limit = key.removeprefix("limits.")
        value = getattr(limits, limit)[axis]
        working = working_frequencies_hz(limits, control)
        frequencies = f"control.excitation_hz {_runs(working, FREQUENCY_STEP_HZ)}" if working else ""
        rates = working_rates_hz(limits, control) if control.rate_hz != DEFAULT_RATE_HZ else None
        fades = " (its fades' included)" if key == "limits.max_jerk_mps3" else ""
        cannot = (
            f"cannot reach the report cell's edge ({edge_mps:g} m/s) on the {AXIS_NAMES[axis]} axis: {key} "
            f"{value:g}{fades} allows {reach_mps:.3g} m/s of it, so it would never be flown"
        )
        if rates is not None:  # the rate is what makes it fail
            also = f", or {frequencies} at this rate" if frequencies else ""
            return ExcitationProblem(
                "control.rate_hz",
                f"control.rate_hz {control.rate_hz:g}: at this rate (its fades' jerk grows with it) a hover's "
                f"drift-sensing wobble at control.excitation_hz {control.excitation_hz:g} {cannot} (at the default "
                f"{DEFAULT_RATE_HZ:g} Hz it would be); set control.rate_hz between {rates[0]:g} and {rates[1]:g} "
                f"Hz{also}, or {TURN_OFF}",
            )
        cure = (
            f"set {frequencies}"
            if working
            else f"no frequency up to {MAX_EXCITATION_HZ:g} Hz reaches it within these limits: raise {key}"
        )
        return ExcitationProblem(
            "control.excitation_hz",
            f"control.excitation_hz {control.excitation_hz:g}: a hover's drift-sensing wobble {cannot}; {cure}, or "
            f"{TURN_OFF}",
        )
    return None


def check_excitation(profile: Profile, label: str) -> None:
    """ProfileError (exit 2) naming ``label`` (the profile's file, or the variable that set the key at fault) when
    ``excitation_problem`` finds one."""
    problem = excitation_problem(profile)
    if problem is not None:
        where = field_origin(tuple(problem.key.split(".")), label)
        raise ProfileError([f"{where}: {problem.why}"])
