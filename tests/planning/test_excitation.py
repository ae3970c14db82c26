"""Active sensing of the drift: the wobble where a plan's reports would say nothing, and what it buys."""

from __future__ import annotations

import math

import numpy as np
import pytest
from planning_paths import shape

from controller.backends.tello_units import rc_from_setpoint, setpoint_from_rc
from controller.messages import FlightPlan, frozen_array
from controller.planning.drift_filter import DriftFilter
from controller.planning.estimator import flight_estimator
from controller.planning.excitation import edge_distance_mps, excitation_amplitude_mps, with_excitation
from controller.planning.limit_use import limit_use
from controller.planning.planner import make_plan
from controller.planning.tracker import make_tracker, tracked_plans
from controller.planning.volume import box_bounds, describe_breach, outside_box, wall_margin_m
from controller.profile import ControlProfile, FlightVolumeProfile, LimitsProfile, Profile, SafetyProfile

DT_S = 0.05
HALF_CELL = 0.05  # the reports' dm/s cell's half width


def cruise(
    velocity_mps: tuple[float, float], seconds: float = 8.0, start_m: tuple[float, float, float] = (0.0, 0.0, 0.8)
) -> FlightPlan:
    """A plan flying a constant horizontal velocity (0, 0: a hover) from ``start_m``."""
    t_s = np.arange(round(seconds / DT_S) + 1) * DT_S
    velocity = np.column_stack([np.full_like(t_s, velocity_mps[0]), np.full_like(t_s, velocity_mps[1]), 0.0 * t_s])
    position = np.array(start_m) + velocity * t_s[:, None]
    return FlightPlan(
        DT_S, frozen_array(t_s), frozen_array(position), frozen_array(velocity), frozen_array(0 * velocity)
    )


def test_that_the_edge_distance_is_zero_on_an_edge_and_half_a_step_mid_cell() -> None:
    distance = edge_distance_mps(np.array([0.0, 0.05, -0.05, 0.12, -0.27, 0.3]))
    assert distance == pytest.approx([0.05, 0.0, 0.0, 0.03, 0.02, 0.05], abs=1e-12)


def test_that_a_hover_gets_a_zero_mean_wobble_whose_peaks_reach_the_cell_edges() -> None:
    profile = Profile()
    plan = cruise((0.0, 0.0))
    aimed = with_excitation(plan, profile)
    middle = slice(len(plan.t_s) // 4, 3 * len(plan.t_s) // 4)
    for axis in (0, 1):
        peak = np.abs(aimed.velocity_mps[middle, axis]).max()
        assert 0.05 < peak <= profile.control.excitation_max_mps + 1e-9  # past the edge at +-0.05 m/s
        offset = aimed.position_m[:, axis] - plan.position_m[:, axis]
        reach_m = profile.control.excitation_max_mps / (2 * math.pi * profile.control.excitation_hz)
        assert np.abs(offset).max() <= reach_m + 1e-9 and abs(offset.mean()) < 0.1 * reach_m
        assert offset[0] == pytest.approx(0.0, abs=1e-12) and offset[-1] == pytest.approx(0.0, abs=1e-12)
        # the velocity and acceleration are the position's own derivatives (what the feed-forward flies)
        assert np.gradient(aimed.position_m[:, axis], DT_S)[2:-2] == pytest.approx(
            aimed.velocity_mps[2:-2, axis], abs=0.004
        )
        assert np.gradient(aimed.velocity_mps[:, axis], DT_S)[2:-2] == pytest.approx(
            aimed.acceleration_mps2[2:-2, axis],
            abs=0.08,  # (central differences: a few per cent)
        )
    assert np.array_equal(aimed.position_m[:, 2], plan.position_m[:, 2])  # the height is measured: no wobble


def _sweep(seconds: float) -> FlightPlan:
    """Right: 3 s at -0.45 m/s, a steady sweep to +0.45 m/s in ``seconds``, 3 s at +0.45; forward: at rest."""
    t_s = np.arange(round((6.0 + seconds) / DT_S) + 1) * DT_S
    right = np.clip(-0.45 + 0.9 * (t_s - 3.0) / seconds, -0.45, 0.45)
    sweep = np.column_stack([right, 0.0 * t_s, 0.0 * t_s])
    return FlightPlan(DT_S, frozen_array(t_s), frozen_array(0 * sweep), frozen_array(sweep), frozen_array(0 * sweep))


def test_that_a_plan_crossing_cell_edges_or_at_the_limit_gets_none() -> None:
    profile = Profile()
    fast = _sweep(2.0)  # an edge crossed every 0.22 s: an edge is always near
    crossing = excitation_amplitude_mps(fast, profile)
    assert crossing[:, 0].max() == 0.0  # its reports say what they can by themselves; at 0.45 m/s no room is left
    assert crossing[len(fast.t_s) // 2, 1] > 0.05  # forward, at rest: wobbled
    slow = excitation_amplitude_mps(_sweep(8.0), profile)  # an edge every 0.9 s: mid-cell between them for 0.6 s
    assert slow[:, 0].max() > 0.01  # there the reports would say nothing: a wobble between the crossings
    at_limit = excitation_amplitude_mps(cruise((0.5, 0.3)), profile)  # mid-cell both, right at the 0.5 m/s limit
    assert at_limit[:, 0].max() == 0.0  # no room left under the limit
    assert 0.5 - 0.3 > at_limit[:, 1].max() > 0.05  # forward 0.3 m/s: room, wobbled, within the limit's share


def test_that_the_hover_s_wobble_keeps_the_acceleration_and_jerk_limits_too() -> None:
    """Plan plus wobble within every limit, fades included (read from the aim's samples alone: limit_use); at
    1.5 Hz the hover's 0.057 m/s asked A (2 pi f)^2 = 5.1 m/s^3 of a 4 m/s^3 limit, and its fades more."""
    profile = Profile()
    hover = cruise((0.0, 0.0), seconds=12.0)
    aimed = with_excitation(hover, profile)
    assert np.abs(np.asarray(aimed.velocity_mps)[:, :2]).max(axis=0).min() > HALF_CELL  # wobbled past the edges
    use = limit_use(aimed, profile.limits)
    assert use.worst <= 1.0 + 1e-9, (use.velocity, use.acceleration, use.jerk)


@pytest.mark.parametrize("tight", [False, True])
def test_that_the_aim_keeps_every_limit_on_drawn_plans_hop_included(tight: bool) -> None:
    """Drawn plans use their jerk wherever they curve (ruckig's chain chatters even where it holds a speed): the
    aim, with the hop and without, stays within every limit; on the default limits the wobble is still there, on
    tight ones (a jerk limit the hover's wobble cannot reach the edges within) it is dropped, not flown short."""
    profile = Profile()
    if tight:
        # (right's jerk 1.0 swung the figure eight's plan 5.1 cm off the drawn path: refused by the planner now)
        limits = LimitsProfile(max_velocity_mps=(0.3, 0.35, 0.4), max_acceleration_mps2=(0.3, 0.4, 0.8),
                               max_jerk_mps3=(1.5, 1.5, 3.0))  # fmt: skip
        profile = profile.model_copy(update={"limits": limits})
    wobbled = 0
    for name in ("figure8", "star", "zigzag", "line"):
        plan = make_plan(shape(name), profile)
        tracked = tracked_plans(plan, profile)
        for aim, under in ((tracked.aim, plan), (tracked.hopped_aim, tracked.hopped)):
            assert limit_use(aim, profile.limits).worst <= 1.0 + 1e-6, name
            wobbled += int(excitation_amplitude_mps(under, profile).max() > HALF_CELL)
    assert wobbled == (0 if tight else 8)


def test_that_a_wobble_that_cannot_reach_an_edge_within_the_limits_is_not_flown() -> None:
    """Short of the edge the reports say nothing, so a wobble capped below it would only cost: on a jerk limit
    that leaves the right axis short (its steady A (2 pi f)^2 within 0.95 of it) only the forward one wobbles."""
    limits = LimitsProfile(max_jerk_mps3=(2.5, 4.0, 3.0))
    profile = Profile().model_copy(update={"limits": limits})
    amplitude = excitation_amplitude_mps(cruise((0.0, 0.0), seconds=12.0), profile)
    assert amplitude[:, 0].max() == 0.0
    assert amplitude[:, 1].max() == pytest.approx(HALF_CELL + 0.007)


@pytest.mark.parametrize("margin_m", [0.1, 0.001])
def test_that_the_wobble_never_takes_the_aim_past_the_box_the_plan_keeps_to(margin_m: float) -> None:
    """A slow wobble (0.2 Hz: 4.5 cm of position at 0.057 m/s) on a hover at the corner of the box the plan keeps
    to (the volume less ``wall_margin_m``) is cut back where it would pass it: with a near-zero margin and no
    lookahead it would otherwise leave the volume itself, and the geofence would land the drone. Away from the
    walls the same profile still wobbles."""
    control = ControlProfile(excitation_hz=0.2)
    volume = FlightVolumeProfile(margin_m=margin_m)
    profile = Profile().model_copy(
        update={"control": control, "flight_volume": volume, "safety": SafetyProfile(geofence_lookahead_s=0.0)}
    )
    wall_m = wall_margin_m(profile)
    low, high = box_bounds(volume, wall_m)
    for corner in ((low[0], low[1]), (high[0], high[1]), (low[0], high[1])):
        aimed = with_excitation(cruise((0.0, 0.0), seconds=20.0, start_m=(*corner, 0.8)), profile)
        aim_m = np.asarray(aimed.position_m)
        assert not outside_box(aim_m, volume, wall_m).any(), describe_breach(aim_m, volume, wall_m)
        assert limit_use(aimed, profile.limits).worst <= 1.0 + 1e-9
    middle = excitation_amplitude_mps(cruise((0.0, 0.0), seconds=20.0), profile)
    assert np.all(middle.max(axis=0) > HALF_CELL)


def test_that_no_excitation_leaves_the_plan_itself() -> None:
    profile = Profile().model_copy(update={"control": ControlProfile(excitation_max_mps=0.0)})
    plan = cruise((0.0, 0.0))
    assert with_excitation(plan, profile) is plan


def test_that_the_wobble_makes_a_hover_s_reports_tell_the_drift() -> None:
    """The premise: hovering, every report is 0 and says nothing of a drift of mm/s; wobbling to the cells'
    edges, the reports tell it (the drift filter's own reading of them): its offset after 12 s is nearer the truth."""
    profile = Profile()
    plan = cruise((0.0, 0.0), seconds=12.0)
    truth_mps, flown_s = 0.003, float(plan.t_s[-1])  # a steady drift of 1.5 prior standard deviations
    missed: dict[str, list[float]] = {"hover": [], "wobble": []}
    for seed in range(4):
        rng = np.random.default_rng(seed)
        for name, flown in (("hover", plan), ("wobble", with_excitation(plan, profile))):
            drift = DriftFilter(0.0, 0.002, 10.0)
            for _ in range(300):  # 30 s aloft first: the drift's prior spread is its stationary 2 mm/s
                drift.advance(drift.published[0] + 0.1)
            start_s = drift.published[0]
            before = np.array(drift.offset_m(start_s))
            for k in range(0, len(plan.t_s), 2):  # 10 Hz reports
                modelled = flown.velocity_mps[k, :2]
                reported = np.round(10.0 * (modelled + truth_mps + rng.normal(0.0, 0.01, 2))) / 10.0
                drift.advance(start_s + plan.t_s[k])
                drift.update(modelled.tolist(), reported.tolist(), (0.01, 0.01))
            learnt = np.array(drift.offset_m(start_s + flown_s)) - before
            missed[name] += (learnt - truth_mps * flown_s).tolist()
    hover, wobble = (float(np.sqrt(np.mean(np.square(missed[name])))) for name in ("hover", "wobble"))
    assert hover == pytest.approx(truth_mps * flown_s, rel=0.05)  # hovering: nothing learnt
    assert wobble < 0.6 * hover


def test_that_the_tracker_aims_at_the_wobble_but_is_judged_against_the_plan() -> None:
    """Hovering, the commands wobble (the aim) while the reference the flight is scored against stays put."""
    peaks = {}
    for amplitude_mps in (0.0, 0.06):
        control = ControlProfile(identification_hop_m=0.0, excitation_max_mps=amplitude_mps)
        profile = Profile().model_copy(update={"control": control})
        plan = cruise((0.0, 0.0))
        tracker = make_tracker(plan, profile)
        estimator = flight_estimator(profile, plan.position_m[0], 0.0)
        tracker.start(0.0)
        commands = []
        for k in range(len(plan.t_s)):
            t_s = DT_S * k
            estimator.observe(t_s, None)
            assert tracker.reference_m(t_s) == tuple(plan.position_m[0])
            command = tracker.step(t_s, estimator).as_array()
            estimator.propagate(t_s, (float(command[0]), float(command[1]), float(command[2])))  # as sent
            commands.append(command)
        peaks[amplitude_mps] = np.abs(np.array(commands)[:, :2]).max()
    assert peaks[0.0] < 1e-9
    assert peaks[0.06] > 0.05 / 0.78  # at least the wobble's flown peak, through the drone's gain


def _fly_hover_wobble(gain: float, tau_s: float, through_rc: bool) -> tuple[np.ndarray, int]:
    """The tracker hovering with the wobble on a drone it knows (gain, lag, no delay): the flown horizontal
    velocity per tick, and the largest rc sent; ``through_rc``: each command as the Tello's rc carries it."""
    control = ControlProfile(
        identification_hop_m=0.0, initial_velocity_gain=gain, response_lag_s=tau_s, command_delay_s=0.0
    )
    profile = Profile().model_copy(update={"control": control})
    plan = cruise((0.0, 0.0))
    tracker = make_tracker(plan, profile)
    estimator = flight_estimator(profile, plan.position_m[0], 0.0)
    tracker.start(0.0)
    flown, velocity, alpha, largest_rc = [], np.zeros(3), 1.0 - math.exp(-DT_S / tau_s), 0
    for k in range(len(plan.t_s)):
        t_s = DT_S * k
        estimator.observe(t_s, None)
        sent = tracker.step(t_s, estimator)
        if through_rc:
            rc = rc_from_setpoint(sent)
            sent = setpoint_from_rc(rc)
            largest_rc = max(largest_rc, abs(rc[0]), abs(rc[1])) if k > len(plan.t_s) // 4 else largest_rc
        estimator.propagate(t_s, (sent.right_mps, sent.forward_mps, sent.up_mps))  # as the backend reports it
        flown.append(velocity[:2].copy())  # the drone at this tick, then flying what was sent for a tick (a lag)
        velocity = velocity + alpha * (gain * sent.as_array() - velocity)
    return np.array(flown)[len(plan.t_s) // 4 : 3 * len(plan.t_s) // 4], largest_rc


@pytest.mark.parametrize(("gain", "tau_s"), [(1.0, 0.1), (0.78, 0.25), (2.0, 0.1)])
def test_that_the_wobble_survives_the_tello_s_whole_cm_s_rc(gain: float, tau_s: float) -> None:
    """The rc takes whole cm/s (tello_units, as the Tello backend sends it). The wobble is aimed at the flown
    speed, so the command carries it through the lag enlarged by |1 + j w tau| / gain (6.7 cm/s at gain 1.0,
    lag 0.10 s; 3.4 at the identifier's largest gain, 2.0): rounded to whole cm/s it is flown within a few mm/s
    of the unrounded, and still reaches past the cell edges at +-0.05 m/s."""
    exact, _ = _fly_hover_wobble(gain, tau_s, through_rc=False)
    rounded, largest_rc = _fly_hover_wobble(gain, tau_s, through_rc=True)
    assert largest_rc >= 3  # commanded in a few rc steps at least ...
    # ... and flown as without the rounding within under half the report's own noise (0.01 m/s): 0.55, 2.1 and
    # 3.6 mm/s rms here, the rc peaking at 14, 7 and 3 cm/s
    assert np.sqrt(np.mean((rounded - exact) ** 2)) < 0.004
    assert np.all(np.abs(exact).max(axis=0) > HALF_CELL + 0.004)  # the aim: past the edges on both axes
    assert np.all(np.abs(rounded).max(axis=0) > HALF_CELL + 0.004)  # and so it is through the rc
