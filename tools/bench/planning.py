"""Benchmark of planning and tracking: plan timing, retiming quality, closed- against open-loop flights.

    uv run python tools/bench/planning.py            # everything (about a minute on 2 cores)
    uv run python tools/bench/planning.py --quick    # one simulator seed
    uv run python tools/bench/planning.py --only timing|retiming|tracking|gain
    uv run python tools/bench/planning.py --only tracking --seeds 10   # ten simulator seeds per flight
    uv run python tools/bench/planning.py --goal tracking_rmse_worst_cm=2  # a stricter goal for one run

Three parts, each printed as a markdown table (docs/planning.md quotes them):
1. timing: make_plan on 60 s drawings (the issue's budget: 50 ms), median of 7 runs, both retimings;
   and the closed-loop tracker's compute per control tick.
2. retiming: per path, drawn and planned duration, the plan's peak speed per axis against the limit,
   and its largest distance from the fitted geometric path; then how far every plan's velocity strays from its
   positions' change and its acceleration from its velocity's, against the tolerance ``fly`` refuses past.
3. tracking: each plan flown on the simulated Tello (gain 0.78, lag 0.25 s, dm/s telemetry, noise),
   closed loop and the seed's open loop side by side, truth against plan, for simulator seeds 1-3,
   without drift and with 0.002 and 0.005 m/s of (unobservable) drift.
4. gain: closed-loop flights of a drone whose velocity gain differs from the prior the tracker starts with.

Every flight is flown by the daemon's one loop (``run_daemon`` with the plan as its source, as
``handpilot fly`` does): the same controller, supervisor, estimator and tracker as ``handpilot run``.
Goals are judged (tools/bench/goals.py): exit 1 when one is missed.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from goals import Judge, add_goal_arguments  # tools/bench/goals.py, beside this script

from controller.backends.sim import SimBackend
from controller.clock import FakeClock
from controller.flight.daemon import run_daemon
from controller.flight.flight_score import FlightScore
from controller.flight.fly import NoHandFeed
from controller.messages import FlightPlan, FloatArray, Trajectory, frozen_array
from controller.planning.estimator import flight_estimator
from controller.planning.plan_io import plan_from_json, plan_to_json
from controller.planning.planner import derivative_tolerances, make_plan
from controller.planning.retiming import Retiming
from controller.planning.seed_paths import SEED_THESIS_FILES, load_seed_trajectory
from controller.planning.tracker import make_tracker
from controller.planning.volume import fit_into_volume, hover_point, wall_margin_m
from controller.profile import ControlProfile, Profile, SimProfile
from controller.shared_data import SHARED_DATA
from controller.sim.synthetic_hand import SHAPES, shape_path

SEED_DIR = SHARED_DATA / "trajectories" / "seed-thesis"
DRIFTS_MPS = (0.0, 0.002, 0.005)  # the simulator's unobservable drift, m/s std: none, and the two candidates
# Goals per simulator drift (m/s): the worst closed-loop flight and the mean (issue 16: at the default drift a mean
# <= 2 cm, none over 4 cm). At 0.005 m/s only safety is judged: no tracker fed by the Tello's own telemetry holds
# 3 cm there (docs/planning.md), so its rmse is reported without a goal.
WORST_RMSE_CM = {0.0: 3.0, 0.002: 4.0}
MEAN_RMSE_CM = {0.0: 3.0, 0.002: 2.0}


def shape_trajectory(name: str, duration_s: float = 6.0) -> Trajectory:
    """The synthetic shape ``name`` as a camera-frame drawing sampled at 30 Hz (what the planning benches plan)."""
    t_s, position_m = shape_path(name, duration_s=duration_s, rate_hz=30.0)
    return Trajectory(frozen_array(t_s), frozen_array(position_m))


def paths() -> dict[str, Trajectory]:
    found = {name: shape_trajectory(name) for name in SHAPES}
    for file in SEED_THESIS_FILES:
        if (SEED_DIR / file).exists():
            found["seed " + file.removesuffix(".csv").removesuffix("_data")] = load_seed_trajectory(SEED_DIR / file)
    return found


def bench_timing(judge: Judge) -> None:
    print("| 60 s drawing (30 fps) | retiming | plan samples | make_plan median (ms) | max (ms) |")
    print("|---|---|---|---|---|")
    medians_ms: list[float] = []
    for name in ("spiral", "figure8", "zigzag"):
        drawing = shape_trajectory(name, duration_s=60.0)
        for retiming in ("keep-speed", "time-optimal"):
            profile = Profile().model_copy(update={"control": ControlProfile(retiming=retiming)})
            make_plan(drawing, profile)  # warm ruckig's first call
            times_ms = []
            for _ in range(7):
                start = time.perf_counter()
                plan = make_plan(drawing, profile)
                times_ms.append(1e3 * (time.perf_counter() - start))
            medians_ms.append(statistics.median(times_ms))
            print(
                f"| {name} | {retiming} | {len(plan.t_s)} | {statistics.median(times_ms):.1f} | {max(times_ms):.1f} |"
            )
    judge.at_most("make_plan_median_ms", max(medians_ms), 50.0, " ms")


def bench_step_cost(judge: Judge) -> None:
    """The closed-loop tracker's compute per tick over a 30 s plan, with the estimator update it needs."""
    profile = Profile()
    plan = make_plan(shape_trajectory("figure8", duration_s=30.0), profile)
    clock = FakeClock()
    backend = SimBackend(profile.backend.sim, clock)
    backend.connect()
    backend.takeoff()
    clock.advance(profile.backend.sim.takeoff_duration_s + 0.5)
    tracker = make_tracker(plan, profile)
    tracker.start(clock.now_s())
    estimator = flight_estimator(profile, plan.position_m[0], clock.now_s())
    costs_ms = []
    for _ in range(len(plan.t_s)):
        telemetry = backend.telemetry()
        start = time.perf_counter()
        estimator.observe(clock.now_s(), telemetry)
        setpoint = tracker.step(clock.now_s(), estimator)
        costs_ms.append(1e3 * (time.perf_counter() - start))
        sent = backend.send_velocity(setpoint)
        estimator.propagate(clock.now_s(), (sent.right_mps, sent.forward_mps, sent.up_mps))
        clock.advance(plan.dt_s)
    print(f"\nClosed-loop estimator update + tracker.step over a {plan.duration_s:.0f} s plan ({len(costs_ms)} ticks): "
          f"median {statistics.median(costs_ms):.3f} ms, p99 {np.percentile(costs_ms, 99):.3f} ms, "
          f"max {max(costs_ms):.3f} ms.")  # fmt: skip
    judge.at_most("tracker_step_p99_ms", float(np.percentile(costs_ms, 99)), 0.5, " ms")


def _fitted_path(trajectory: Trajectory, plan: FlightPlan, profile: Profile) -> FloatArray:
    """The fitted path the plan flies (with the planner's extra shrink, if it needed one)."""
    volume = profile.flight_volume
    shrink = plan.scale / fit_into_volume(trajectory.position_m, volume, margin_m=wall_margin_m(profile)).scale
    return fit_into_volume(trajectory.position_m, volume, shrink, wall_margin_m(profile)).position_m


def _deviation_m(plan: FlightPlan, fitted_m: FloatArray, profile: Profile) -> float:
    """The plan's largest distance from the straight approach followed by the fitted path (polyline)."""
    corners = np.concatenate([hover_point(profile.flight_volume)[None, :], fitted_m])
    start, step = corners[:-1], np.diff(corners, axis=0)  # the polyline's segments
    offset = plan.position_m[:, None, :] - start[None, :, :]
    along = np.clip(np.sum(offset * step, axis=2) / np.maximum(np.sum(step * step, axis=1), 1e-18), 0.0, 1.0)
    distance = np.linalg.norm(offset - along[:, :, None] * step[None, :, :], axis=2).min(axis=1)
    return float(distance.max())


def _path_start(plan: FlightPlan, fitted_m: FloatArray) -> int:
    """The sample where the path begins: the first at rest on its first point (0 without an approach)."""
    there = np.linalg.norm(plan.position_m - fitted_m[0], axis=1) < 1e-9
    resting = np.linalg.norm(plan.velocity_mps, axis=1) < 1e-9
    return int(np.flatnonzero(there & resting)[0])


def bench_retiming(found: dict[str, Trajectory], judge: Judge) -> None:
    profile = Profile()
    limits = np.array(profile.limits.max_velocity_mps)
    print(f"Limits: v {profile.limits.max_velocity_mps} m/s, a {profile.limits.max_acceleration_mps2} m/s2, "
          f"j {profile.limits.max_jerk_mps3} m/s3.\n")  # fmt: skip
    print("| path | drawn (s) | planned (s) | approach (m / s) | path extent (m) | scale |"
          " peak speed / limit (r, f, u) | off approach + fitted path (cm) |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    worst_ratio = 0.0
    for name, trajectory in found.items():
        plan = make_plan(trajectory, profile)
        fitted_m = _fitted_path(trajectory, plan, profile)
        start = _path_start(plan, fitted_m)
        reach_m = float(np.linalg.norm(plan.position_m[start] - plan.position_m[0]))
        ratio = np.abs(plan.velocity_mps).max(axis=0) / limits
        worst_ratio = max(worst_ratio, float(ratio.max()))
        print(
            f"| {name} | {trajectory.duration_s:.1f} | {plan.duration_s:.1f} | "
            f"{f'{reach_m:.2f} / {plan.t_s[start]:.2f}' if start else 'none'} | "
            f"{np.ptp(plan.position_m[start:], axis=0).max():.2f} | {plan.scale:.2f} | "
            f"{', '.join(f'{r:.2f}' for r in ratio)} | {100 * _deviation_m(plan, fitted_m, profile):.2f} |"
        )
    judge.at_most("plan_peak_speed_over_limit", worst_ratio, 1.0 + 1e-6)


def bench_derivative_agreement(found: dict[str, Trajectory], judge: Judge) -> None:
    """How far each plan handpilot writes (through its file: 6 decimals) strays from the check ``fly`` makes
    (``verify_plan``): its velocity from its positions' change, its acceleration from its velocity's, between
    two samples (against the two samples' mean), as a share of the tolerance. Both retimings, with the approach
    where the fit needs it and always (a path drawn aloft, from 0.3 m right and 0.2 m forward of the hover point),
    at the default rate; then keep-speed at other control rates (the tolerance's jerk term grows as dt^2)."""
    print("\n| retiming | control rate (Hz) | approach | velocity off, worst (m/s) | its share of the tolerance |"
          " acceleration off, worst (m/s2) | its share of the tolerance |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    default_hz = ControlProfile().rate_hz
    retimings: tuple[Retiming, ...] = ("keep-speed", "time-optimal")
    cases = [(retiming, default_hz, aloft) for retiming in retimings for aloft in (False, True)]
    cases += [(retimings[0], rate_hz, False) for rate_hz in (5.0, 10.0, 50.0, 100.0)]
    shares: list[float] = []
    for retiming, rate_hz, aloft in cases:
        profile = Profile().model_copy(update={"control": ControlProfile(retiming=retiming, rate_hz=rate_hz)})
        jerk = np.array(profile.limits.max_jerk_mps3)
        start = hover_point(profile.flight_volume) + np.array([0.3, 0.2, 0.0]) if aloft else None
        off, share = np.zeros(2), np.zeros(2)  # velocity, acceleration
        for trajectory in found.values():
            plan = plan_from_json(plan_to_json(make_plan(trajectory, profile, start)))
            tolerances = derivative_tolerances(plan.dt_s, jerk)
            pairs = ((plan.position_m, plan.velocity_mps), (plan.velocity_mps, plan.acceleration_mps2))
            for kind, ((integral, rate), tolerance) in enumerate(zip(pairs, tolerances, strict=True)):
                miss = np.abs(np.diff(integral, axis=0) / plan.dt_s - 0.5 * (rate[1:] + rate[:-1]))
                off[kind] = max(off[kind], float(miss.max()))
                share[kind] = max(share[kind], float((miss / tolerance).max()))
        print(f"| {retiming} | {rate_hz:g} | {'always' if aloft else 'where needed'} | {off[0]:.5f} | {share[0]:.3f} | "
              f"{off[1]:.4f} | {share[1]:.3f} |")  # fmt: skip
        shares.extend(share.tolist())
    judge.at_most("plan_derivative_off_over_tolerance", max(shares), 0.5)


def _fly(plan: FlightPlan, controller: str, sim: SimProfile, seed: int) -> FlightScore:
    """One flight through the daemon's loop; a flight that ends in a failsafe or tracks nothing scores NaN."""
    profile = Profile()
    clock = FakeClock()
    backend = SimBackend(sim, clock, seed=seed)
    summary = run_daemon(profile, NoHandFeed(), backend, clock, saved_plan=plan, tracker_kind=controller)
    if summary.score is None or summary.exit_code != 0:
        nan = float("nan")
        return FlightScore(0.0, nan, nan, nan, (nan, nan, nan), 0, 0)
    return summary.score


def bench_tracking(found: dict[str, Trajectory], seeds: list[int], judge: Judge) -> None:
    profile = Profile()
    default = profile.backend.sim
    for drift_mps in DRIFTS_MPS:
        sim = default.model_copy(update={"drift_mps": drift_mps})
        label = "no drift" if drift_mps == 0.0 else f"drift {drift_mps:g} m/s"
        label += ", the default" if drift_mps == default.drift_mps else ""
        print(f"\nSimulator ({label}): gain {sim.velocity_gain}, lag {sim.velocity_time_constant_s} s, "
              f"noise {sim.velocity_noise_mps} m/s, drift {sim.drift_mps} m/s; seeds {seeds}.\n")  # fmt: skip
        print("| path | closed rmse (cm) mean / worst | closed max (cm) | open rmse (cm) | closed / open worst |"
              " violations | breaches |")  # fmt: skip
        print("|---|---|---|---|---|---|---|")
        all_closed: list[float] = []
        all_ratios: list[float] = []
        violations = 0
        for name, trajectory in found.items():
            plan = make_plan(trajectory, profile)
            closed = [_fly(plan, "closed-loop", sim, seed) for seed in seeds]
            opened = [_fly(plan, "open-loop", sim, seed) for seed in seeds]
            rmse = [s.tracking_rmse_m for s in closed]
            ratios = [c.tracking_rmse_m / o.tracking_rmse_m for c, o in zip(closed, opened, strict=True)]
            all_closed += rmse
            all_ratios += ratios
            violations += sum(s.limit_violations + s.geofence_breaches for s in closed)
            print(
                f"| {name} | {100 * statistics.mean(rmse):.2f} / {100 * max(rmse):.2f} | "
                f"{100 * max(s.max_error_m for s in closed):.1f} | "
                f"{100 * statistics.mean(s.tracking_rmse_m for s in opened):.1f} | {max(ratios):.2f} | "
                f"{sum(s.limit_violations for s in closed + opened)} | {sum(s.geofence_breaches for s in closed + opened)} |"
            )
        over = sum(rmse > 0.03 for rmse in all_closed)
        print(f"\nAll {len(all_closed)} closed-loop flights: mean rmse {100 * statistics.mean(all_closed):.2f} cm, "
              f"worst {100 * max(all_closed):.2f} cm, {over} above 3 cm; closed / open above 0.25 in "
              f"{sum(r > 0.25 for r in all_ratios)}.")  # fmt: skip
        tag = "no_drift" if drift_mps == 0.0 else f"drift_{drift_mps:g}"
        worst_cm = 100 * max(all_closed) if all(np.isfinite(all_closed)) else float("nan")
        if drift_mps in WORST_RMSE_CM:
            mean_cm = 100 * statistics.mean(all_closed) if all(np.isfinite(all_closed)) else float("nan")
            judge.at_most(f"tracking_rmse_worst_cm_{tag}", worst_cm, WORST_RMSE_CM[drift_mps], " cm")
            judge.at_most(f"tracking_rmse_mean_cm_{tag}", mean_cm, MEAN_RMSE_CM[drift_mps], " cm")
        if drift_mps == 0.0:
            judge.at_most("closed_over_open_worst", max(all_ratios), 0.25)
        judge.at_most(f"violations_and_breaches_{tag}", violations, 0)


def bench_gain_prior(judge: Judge) -> None:
    """A drone whose gain differs from the prior (0.78): the six shapes, seeds 1 and 2, no drift."""
    profile = Profile()
    plans = {name: make_plan(shape_trajectory(name), profile) for name in SHAPES}
    print("| drone gain | closed rmse (cm) mean | worst | violations |")
    print("|---|---|---|---|")
    worst_cm = 0.0
    for gain in (0.65, 0.78, 0.9, 1.0):
        sim = profile.backend.sim.model_copy(update={"drift_mps": 0.0, "velocity_gain": gain})
        scores = [_fly(plan, "closed-loop", sim, seed) for plan in plans.values() for seed in (1, 2)]
        rmse = [s.tracking_rmse_m for s in scores]
        worst_cm = max(worst_cm, 100 * max(rmse)) if all(np.isfinite(rmse)) else float("nan")
        print(f"| {gain:g} | {100 * statistics.mean(rmse):.2f} | {100 * max(rmse):.2f} | "
              f"{sum(s.limit_violations for s in scores)} |")  # fmt: skip
    judge.at_most("gain_prior_rmse_worst_cm", worst_cm, 3.0, " cm")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one simulator seed")
    parser.add_argument("--seeds", type=int, default=3, help="simulator seeds 1..N per flight (default 3)")
    parser.add_argument("--only", choices=("timing", "retiming", "tracking", "gain"), default=None)
    add_goal_arguments(parser)
    args = parser.parse_args()
    judge = Judge("planning", args.goal)
    found = paths()
    if args.only in (None, "timing"):
        print("## Planning time\n")
        bench_timing(judge)
        bench_step_cost(judge)
    if args.only in (None, "retiming"):
        print("\n## Retiming\n")
        bench_retiming(found, judge)
        bench_derivative_agreement(found, judge)
    if args.only in (None, "tracking"):
        print("\n## Tracking")
        bench_tracking(found, [1] if args.quick else list(range(1, args.seeds + 1)), judge)
    if args.only in (None, "gain"):
        print("\n## A drone gain other than the prior\n")
        bench_gain_prior(judge)
    return judge.verdict()


if __name__ == "__main__":
    raise SystemExit(main())
