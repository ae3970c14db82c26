"""Tracking benchmark: drones the tracker has never met, judged flight by flight (exit 1 when one misses).

    uv run python tools/bench/tracking.py                  # all three parts (several minutes on 2 cores)
    uv run python tools/bench/tracking.py --only family    # the plant family: 54 flights
    uv run python tools/bench/tracking.py --only drift --seeds 10   # default simulator, 100 flights
    uv run python tools/bench/tracking.py --only drift --first-seed 11   # the same on held-out drift draws
    uv run python tools/bench/tracking.py --only drift --drift-mps 0.006 --drift-time-constant-s 3   # another drift
    uv run python tools/bench/tracking.py --only family --speed-report-rounding toward_zero   # truncating reports
    uv run python tools/bench/tracking.py --only family --deadband-mps 0.04   # a Tello with an rc deadband
    uv run python tools/bench/tracking.py --only mismatch  # drifts unlike the filter's prior, filter on and off
    uv run python tools/bench/tracking.py --only drift --estimate-drift-std-mps 0.001 \
        --estimate-drift-sizes-mps 0.00025,0.0005,0.001,0.002,0.004,0.008 --estimate-drift-time-factors 0.3,1,3
                                                           # the drift's size learnt in flight (docs/planning.md)
    uv run python tools/bench/tracking.py --only synth     # scripted synthetic-hand runs, 48 runs
    uv run python tools/bench/tracking.py --quick          # one plan per part, fewer seeds: while developing

1. family: velocity gain {0.55, 0.78, 1.0} x time constant {0.10, 0.25, 0.45} s x command delay
   {0, 0.15} s, drift 0, on the figure-eight, spiral and star plans, each flown by ``run_fly`` (what
   ``handpilot fly PLAN --backend sim:1 --json`` runs) with the simulator set as the
   ``HANDPILOT_BACKEND__SIM__*`` overrides set it. A flight passes with tracking rmse <= 3 cm, no limit
   violation, no geofence breach, and the identified gain and time constant within 20 % and the delay
   within 0.05 s of the simulator's. Judged with it, in this part and the next: no flight's aim (what the tracker
   aims at: the plan plus the drift's wobble, hop or not) past a velocity, acceleration or jerk limit, read from
   its samples (``limit_use``; the shares are printed per plan and per path).
2. drift: the default simulator (drift 0.002 m/s, delay 0.1 s) on the six synthetic shapes and the
   seed's four trajectories, simulator seeds 1..N (``--first-seed``, ``--seeds``): mean rmse <= 2 cm, none above 4 cm, no failsafe; the
   flights run in two worker processes (``--jobs``) and the worst five are listed with their seeds.
   ``--drift-mps``, ``--drift-time-constant-s`` and ``--drift-bias-mps`` set the simulator's drift (as the
   ``HANDPILOT_BACKEND__SIM__*`` overrides would); the rmse goals are issue 16's for the default drift, so
   with the drift moved only the safety goals (no violation, breach or failsafe) judge.
   ``--speed-report-rounding toward_zero`` flies the family, drift and mismatch parts with a Tello that truncates its
   speed reports toward zero (``backend.sim.speed_report_rounding``) instead of rounding them to the nearest.
   ``--deadband-mps`` gives the simulator an rc deadband (``backend.sim.deadband_mps``: each velocity channel
   flies its first cm/s as nothing) in the family and the drift part alike; the drift part's rmse goals then
   do not judge either.
2b. mismatch: the drift part over drifts unlike the simulator's default (the estimate's prior, ``control.drift_*``,
   was one filter of 2 mm/s and 10 s until it learnt the drift's size, drift_mixture.py): drift std {1, 2, 4, 6} mm/s x correlation
   time {3, 10, 30} s, and a steady bias of 2 and 4 mm/s, seeds 1..N (default 4), each flown with the drift
   estimate (filter and wobble) and without it (``control.drift_std_mps`` 0, ``control.excitation_max_mps``
   0): mean / worst rmse and flights above 4 cm of both, and what the estimate buys (off minus on). Judged:
   no violation, breach or failsafe, and the estimate no worse than none on average in any cell.
3. synth: ``handpilot synth --shape S --script full --seed K`` replayed through ``handpilot run
   --backend sim:SEED`` for the six shapes and seeds 0-7, SEED each run's own simulator seed derived from S
   and K (``controller.sim.interaction.simulator_seed``, printed): 48 drift draws, not one. No run may end in
   a geofence failsafe, nor in one of the following guard (a drone that flies what it is told is never judged
   not to follow); the spread of the tracking error over the runs is printed.
"""

from __future__ import annotations

import argparse
import functools
import itertools
import json
import statistics
import subprocess
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from pathlib import Path
from typing import Any

from goals import Judge, add_goal_arguments
from planning import paths, shape_trajectory
from pydantic import ValidationError

from controller.flight.fly import run_fly
from controller.messages import FlightPlan
from controller.planning.limit_use import limit_use
from controller.planning.planner import make_plan
from controller.planning.tracker import tracked_plans
from controller.profile import Profile, SimProfile
from controller.report.progress import with_progress
from controller.sim.interaction import simulator_seed
from controller.sim.synthetic_hand import SHAPES

GAINS = (0.55, 0.78, 1.0)
TIME_CONSTANTS_S = (0.10, 0.25, 0.45)
DELAYS_S = (0.0, 0.15)
FAMILY_PLANS = ("figure8", "spiral", "star")
RMSE_GOAL_M = 0.03
GAIN_TOLERANCE = 0.2
TIME_CONSTANT_TOLERANCE = 0.2
DELAY_TOLERANCE_S = 0.05
DRIFT_MEAN_GOAL_M = 0.02
DRIFT_WORST_GOAL_M = 0.04
SYNTH_SEEDS = 8
MISMATCH_DRIFTS_MPS = (0.001, 0.002, 0.004, 0.006)
MISMATCH_TIME_CONSTANTS_S = (3.0, 10.0, 30.0)
MISMATCH_BIASES_MPS = (0.002, 0.004)  # a steady drift (drift std 0), direction drawn per flight
MISMATCH_SEEDS = 4
AIM_SLACK = 1e-6  # relative: ruckig's own numerical slack on a limit (planner.LIMIT_TOLERANCE)
ROOT = Path(__file__).resolve().parents[2]


def _with_sim(profile: Profile, **sim: float | str) -> Profile:
    """The profile with ``backend.sim`` overridden, as HANDPILOT_BACKEND__SIM__* would."""
    backend = profile.backend.model_copy(update={"sim": profile.backend.sim.model_copy(update=sim)})
    return profile.model_copy(update={"backend": backend})


def _with_control(profile: Profile, **control: float | tuple[float, ...]) -> Profile:
    """The profile with ``control`` overridden, as HANDPILOT_CONTROL__* would."""
    return profile.model_copy(update={"control": profile.control.model_copy(update=control)})


def _without_drift_estimate(profile: Profile) -> Profile:
    """The drift not estimated at all: the filter's prior 0 (it reads nothing) and no wobble to sense it with."""
    return _with_control(profile, drift_std_mps=0.0, excitation_max_mps=0.0)


def _aim_shares(plan: FlightPlan, profile: Profile) -> tuple[float, float, float]:
    """What the tracker aims at when it flies ``plan`` (the plan plus the drift's wobble, after the identification
    hop or without it: whichever it flies, both are read), its peak velocity, acceleration and jerk as shares of the
    limits, worst axis (``limit_use``: from the samples alone; 1.0 is at the limit). It depends on the plan and the
    profile only, so it is each flight's of that plan."""
    tracked = tracked_plans(plan, profile)
    uses = [limit_use(aim, profile.limits) for aim in (tracked.aim, tracked.hopped_aim)]
    return (
        max(float(u.velocity.max()) for u in uses),
        max(float(u.acceleration.max()) for u in uses),
        max(float(u.jerk.max()) for u in uses),
    )


def _shares_text(shares: tuple[float, float, float]) -> str:
    return " / ".join(f"{share:.2f}" for share in shares)


def _judge_aims(judge: Judge, part: str, shares: dict[str, tuple[float, float, float]], flights_each: int) -> None:
    """The aims' line and goal: no flight's aim past a limit (a share above 1 beyond ruckig's numerical slack)."""
    past = [name for name, share in shares.items() if max(share) > 1.0 + AIM_SLACK]
    velocity, acceleration, jerk = (max(share[k] for share in shares.values()) for k in range(3))
    print(f"The aim (plan + wobble) past a limit on {flights_each * len(past)} of {flights_each * len(shares)} "
          f"flights ({', '.join(past) or 'none'}); its worst velocity / acceleration / jerk "
          f"{_shares_text((velocity, acceleration, jerk))} x the limit (goal: none past 1).")  # fmt: skip
    judge.at_most(f"{part}_aim_past_limits", flights_each * len(past), 0)


def _misses(score: dict[str, Any], gain: float, tau_s: float, delay_s: float) -> list[str]:
    found = score["identified"] or {}
    misses = []
    if score["tracking_rmse_m"] > RMSE_GOAL_M:
        misses.append(f"rmse {100 * score['tracking_rmse_m']:.2f} cm > {100 * RMSE_GOAL_M:g}")
    if score["limit_violations"]:
        misses.append(f"{score['limit_violations']} limit violations")
    if score["geofence_breaches"]:
        misses.append(f"{score['geofence_breaches']} geofence breaches")
    if score["failsafe_reason"]:
        misses.append(f"failsafe: {score['failsafe_reason']}")
    if abs(found.get("velocity_gain", 0.0) / gain - 1.0) > GAIN_TOLERANCE:
        misses.append(f"gain {found.get('velocity_gain')} vs {gain}")
    if abs(found.get("time_constant_s", 0.0) / tau_s - 1.0) > TIME_CONSTANT_TOLERANCE:
        misses.append(f"time constant {found.get('time_constant_s')} vs {tau_s}")
    if abs(found.get("delay_s", -1.0) - delay_s) > DELAY_TOLERANCE_S:
        misses.append(f"delay {found.get('delay_s')} vs {delay_s}")
    return misses


def _relative_miss(score: dict[str, Any], gain: float, tau_s: float) -> float:
    found = score["identified"]
    return max(abs(float(found["velocity_gain"]) / gain - 1.0), abs(float(found["time_constant_s"]) / tau_s - 1.0))


def bench_family(plans: dict[str, FlightPlan], profile: Profile, judge: Judge) -> None:
    """The plant family, every flight judged."""
    plants = list(itertools.product(GAINS, TIME_CONSTANTS_S, DELAYS_S))
    deadband = f", rc deadband {profile.backend.sim.deadband_mps:g} m/s" if profile.backend.sim.deadband_mps else ""
    print(f"Plant family: {len(plants)} plants x {len(plans)} plans, drift 0{deadband}, simulator seed 1, speed reports "
          f"{profile.backend.sim.speed_report_rounding}; goals: rmse <= "
          f"{100 * RMSE_GOAL_M:g} cm, 0 violations, 0 breaches, identified gain and time constant within "
          f"{100 * GAIN_TOLERANCE:g} %, delay within {DELAY_TOLERANCE_S:g} s.\n")  # fmt: skip
    print("| gain | time constant (s) | delay (s) | " + " | ".join(f"{name} rmse (cm)" for name in plans)
          + " | identified gain / time constant (s) / delay (s), worst of the plans | verdict |")  # fmt: skip
    print("|---|---|---|" + "---|" * len(plans) + "---|---|")
    missed = 0
    worst_rmse = 0.0
    every_rmse: list[float] = []
    worst_max_error_m = worst_gain = worst_tau = worst_delay_s = worst_deadband_mps = 0.0
    deadband_mps = profile.backend.sim.deadband_mps
    for gain, tau_s, delay_s in with_progress(plants, len(plants), "plant family"):
        sim = _with_sim(profile, velocity_gain=gain, velocity_time_constant_s=tau_s, command_delay_s=delay_s,
                        drift_mps=0.0)  # fmt: skip
        scores = {name: run_fly(plan, sim, "sim:1")[0] for name, plan in plans.items()}
        problems = {name: _misses(score, gain, tau_s, delay_s) for name, score in scores.items()}
        missed += sum(bool(p) for p in problems.values())
        worst_rmse = max([worst_rmse] + [s["tracking_rmse_m"] for s in scores.values()])
        every_rmse += [s["tracking_rmse_m"] for s in scores.values()]
        for score in scores.values():
            found = score["identified"] or {}
            worst_max_error_m = max(worst_max_error_m, score["max_error_m"] or 0.0)
            worst_gain = max(worst_gain, abs(found.get("velocity_gain", 0.0) / gain - 1.0))
            worst_tau = max(worst_tau, abs(found.get("time_constant_s", 0.0) / tau_s - 1.0))
            worst_delay_s = max(worst_delay_s, abs(found.get("delay_s", -1.0) - delay_s))
            worst_deadband_mps = max(worst_deadband_mps, abs(found.get("deadband_mps", -1.0) - deadband_mps))

        worst = max(scores.values(), key=functools.partial(_relative_miss, gain=gain, tau_s=tau_s))["identified"]
        verdict = "; ".join(f"{name}: {', '.join(p)}" for name, p in problems.items() if p) or "pass"
        print(f"| {gain:g} | {tau_s:g} | {delay_s:g} | "
              + " | ".join(f"{100 * s['tracking_rmse_m']:.2f}" for s in scores.values())
              + f" | {worst['velocity_gain']:.3f} / {worst['time_constant_s']:.3f} / {worst['delay_s']:.3f} | {verdict} |")  # fmt: skip
    total = len(plants) * len(plans)
    shares = {name: _aim_shares(plan, profile) for name, plan in plans.items()}
    print("\nThe aim of each plan (the same on every plant), peak velocity / acceleration / jerk x the limit: "
          + ", ".join(f"{name} {_shares_text(share)}" for name, share in shares.items()))  # fmt: skip
    print(f"Family: {total - missed} of {total} flights pass (worst rmse {100 * worst_rmse:.2f} cm, mean "
          f"{100 * statistics.mean(every_rmse):.2f} cm; worst error at any tick {100 * worst_max_error_m:.1f} cm); "
          f"goal: all. Identified on every flight within {100 * worst_gain:.1f} % (gain), {100 * worst_tau:.1f} % "
          f"(time constant), {worst_delay_s:.3f} s (delay), {worst_deadband_mps:.3f} m/s (deadband, "
          f"{deadband_mps:g} flown).")  # fmt: skip
    _judge_aims(judge, "family", shares, len(plants))
    judge.at_most("family_worst_rmse_cm", 100 * worst_rmse, 100 * RMSE_GOAL_M, " cm")
    judge.at_most("family_flights_missed", missed, 0)


def _drift_flight(plan: FlightPlan, profile: Profile, seed: int) -> dict[str, Any]:
    """One drift flight (in a worker process)."""
    return run_fly(plan, profile, f"sim:{seed}")[0]


def _fly_all(flights: list[tuple[FlightPlan, Profile, int]], jobs: int, label: str) -> list[dict[str, Any]]:
    """Each (plan, profile, seed) flown in ``jobs`` worker processes; the scores in the same order."""
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futures = [pool.submit(_drift_flight, plan, profile, seed) for plan, profile, seed in flights]
        return [f.result() for f in with_progress(futures, len(futures), label)]


def _prior_text(profile: Profile) -> str:
    """What the drift estimate assumes before a flight (``control.drift_*``, drift_mixture.flight_drift)."""
    control = profile.control
    # no sizes: the one std, control.drift_std_mps (as flight_drift reads them)
    sizes, times = control.drift_std_sizes_mps or (control.drift_std_mps,), control.drift_time_constant_factors
    if control.drift_std_mps <= 0.0:
        return "no drift estimate"
    if len(sizes) == len(times) == 1:
        return f"the drift filter's prior {sizes[0]:g} m/s, {times[0] * control.drift_time_constant_s:g} s"
    std = (
        f"std {1000 * sizes[0]:g} mm/s"
        if len(sizes) == 1
        else f"std among {', '.join(f'{1000 * s:g}' for s in sizes)} mm/s (exponential, mean "
        f"{1000 * control.drift_std_mps:g} mm/s)"
    )
    among = "" if len(times) == 1 else " among"
    return (
        f"the drift estimate's prior: {std} x correlation time{among} "
        f"{', '.join(f'{f * control.drift_time_constant_s:g}' for f in times)} s"
    )


def _drift_text(sim: SimProfile) -> str:
    bias = f", steady bias {sim.drift_bias_mps} m/s" if sim.drift_bias_mps else ""
    deadband = f", rc deadband {sim.deadband_mps:g} m/s" if sim.deadband_mps else ""
    return f"drift {sim.drift_mps} m/s (correlation time {sim.drift_time_constant_s:g} s){bias}{deadband}"


def bench_drift(found: dict[str, FlightPlan], profile: Profile, seeds: list[int], jobs: int, judge: Judge) -> None:
    """The default simulator, drift included: mean and worst rmse over paths x seeds (the rmse goals for the
    default drift only)."""
    sim = profile.backend.sim
    default_drift = Profile().backend.sim
    judged = (sim.drift_mps, sim.drift_time_constant_s, sim.drift_bias_mps, sim.deadband_mps) == (
        default_drift.drift_mps, default_drift.drift_time_constant_s, default_drift.drift_bias_mps,
        default_drift.deadband_mps)  # fmt: skip
    print(f"\n{'Default' if judged else 'Drift-set'} simulator: gain {sim.velocity_gain}, time constant "
          f"{sim.velocity_time_constant_s} s, delay {sim.command_delay_s} s, {_drift_text(sim)}, speed reports "
          f"{sim.speed_report_rounding}; seeds "
          f"{seeds[0]}-{seeds[-1]}; {_prior_text(profile)}.\n")  # fmt: skip
    flights = list(itertools.product(found, seeds))
    scores = _fly_all([(found[name], profile, seed) for name, seed in flights], jobs, "drift")
    by_flight = dict(zip(flights, scores, strict=True))
    shares = {name: _aim_shares(plan, profile) for name, plan in found.items()}
    print("| path | rmse (cm) mean | worst (seed) | violations | breaches | failsafes | aim: velocity / acceleration / "
          "jerk (x limit) |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for name in found:
        mine = {seed: by_flight[name, seed] for seed in seeds}
        rmse = {seed: s["tracking_rmse_m"] for seed, s in mine.items()}
        worst_seed = max(rmse, key=lambda k: rmse[k])
        print(f"| {name} | {100 * statistics.mean(rmse.values()):.2f} | {100 * rmse[worst_seed]:.2f} ({worst_seed}) | "
              f"{sum(s['limit_violations'] for s in mine.values())} | "
              f"{sum(s['geofence_breaches'] for s in mine.values())} | "
              f"{sum(bool(s['failsafe_reason']) for s in mine.values())} | {_shares_text(shares[name])} |")  # fmt: skip
    every = [s["tracking_rmse_m"] for s in scores]
    bad = sum(s["limit_violations"] + s["geofence_breaches"] for s in scores)
    failsafes = sum(bool(s["failsafe_reason"]) for s in scores)
    reasons = sorted({s["failsafe_reason"] for s in scores if s["failsafe_reason"]})
    mean_m, worst_m = statistics.mean(every), max(every)
    over = sum(r > DRIFT_WORST_GOAL_M for r in every)
    worst_five = sorted(by_flight.items(), key=lambda item: -item[1]["tracking_rmse_m"])[:5]
    identified = [s["identified"] for s in scores if s["identified"]]
    print("\nIdentified, mean (min-max) over the flights: " + ", ".join(
        f"{key} {statistics.mean(f[key] for f in identified):.3f} ({min(f[key] for f in identified):.3f}-"
        f"{max(f[key] for f in identified):.3f})" for key in ("velocity_gain", "time_constant_s", "delay_s",
                                                               "deadband_mps")))  # fmt: skip
    print("Worst flights: " + ", ".join(f"{name} seed {seed} {100 * s['tracking_rmse_m']:.2f} cm"
                                          for (name, seed), s in worst_five))  # fmt: skip
    print(f"All {len(every)} flights: mean rmse {100 * mean_m:.2f} cm (goal <= {100 * DRIFT_MEAN_GOAL_M:g}), worst "
          f"{100 * worst_m:.2f} cm, {over} above {100 * DRIFT_WORST_GOAL_M:g} cm (goal: none); "
          f"{bad} violations or breaches (goal: none); {failsafes} failsafes ({'; '.join(reasons) or '-'}; goal: none).")  # fmt: skip
    _judge_aims(judge, "drift", shares, len(seeds))
    if judged:
        judge.at_most("drift_mean_rmse_cm", 100 * mean_m, 100 * DRIFT_MEAN_GOAL_M, " cm")
        judge.at_most("drift_worst_rmse_cm", 100 * worst_m, 100 * DRIFT_WORST_GOAL_M, " cm")
    else:
        print(
            "(The rmse goals are the default simulator's: with its drift or deadband moved only the safety goals "
            "judge.)"
        )
    judge.at_most("drift_violations_and_breaches", bad, 0)
    judge.at_most("drift_failsafes", failsafes, 0)


def _mismatch_cells() -> list[tuple[float, float, float]]:
    """(drift std, correlation time, steady bias) of each cell of the mismatch table."""
    wander = [(std, tau_s, 0.0) for std in MISMATCH_DRIFTS_MPS for tau_s in MISMATCH_TIME_CONSTANTS_S]
    return wander + [(0.0, 10.0, bias) for bias in MISMATCH_BIASES_MPS]


def _cell_text(values_m: list[float]) -> str:
    """mean / worst (cm) / flights above the worst goal."""
    over = sum(r > DRIFT_WORST_GOAL_M for r in values_m)
    return f"{100 * statistics.mean(values_m):.2f} / {100 * max(values_m):.2f} / {over}"


def bench_mismatch(found: dict[str, FlightPlan], profile: Profile, seeds: list[int], jobs: int, judge: Judge) -> None:
    """Drifts unlike the simulator's default, flown with the drift estimate and without it, flight for flight."""
    estimates = {"on": profile, "off": _without_drift_estimate(profile)}
    cells = _mismatch_cells()
    print(f"\nDrift mismatch: {_prior_text(profile)}; "
          f"the simulator's drift per row; {len(found)} paths x seeds {seeds[0]}-{seeds[-1]} per cell, each flown "
          "with the drift estimate (filter and wobble) and without it (control.drift_std_mps 0, "
          "control.excitation_max_mps 0).\n")  # fmt: skip
    keys = list(itertools.product(cells, estimates, found, seeds))
    runs = [(found[name], _with_sim(estimates[which], drift_mps=std, drift_time_constant_s=tau_s,
                                    drift_bias_mps=bias), seed)
            for (std, tau_s, bias), which, name, seed in keys]  # fmt: skip
    scores = dict(zip(keys, _fly_all(runs, jobs, "drift mismatch"), strict=True))
    print("| drift std (mm/s) | correlation time (s) | steady bias (mm/s) | estimate on: mean / worst (cm) / above "
          "4 cm | off: mean / worst / above 4 cm | off - on, mean (cm) | flights better / worse |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    worse_cells = bad = failsafes = 0
    for cell in cells:
        rmse = {which: [scores[cell, which, name, seed]["tracking_rmse_m"] for name in found for seed in seeds]
                for which in estimates}  # fmt: skip
        gain_m = statistics.mean(rmse["off"]) - statistics.mean(rmse["on"])
        better = sum(off > on for on, off in zip(rmse["on"], rmse["off"], strict=True))
        worse = sum(off < on for on, off in zip(rmse["on"], rmse["off"], strict=True))
        worse_cells += gain_m < 0.0
        std, tau_s, bias = cell
        print(f"| {1000 * std:g} | {tau_s:g} | {1000 * bias:g} | {_cell_text(rmse['on'])} | {_cell_text(rmse['off'])} "
              f"| {100 * gain_m:+.2f} | {better} / {worse} |")  # fmt: skip
    for score in scores.values():
        bad += score["limit_violations"] + score["geofence_breaches"]
        failsafes += bool(score["failsafe_reason"])
    print(f"\n{len(scores)} flights: {bad} violations or breaches, {failsafes} failsafes (goal: none); the estimate "
          f"worse than none on average in {worse_cells} of {len(cells)} cells (goal: none).")  # fmt: skip
    judge.at_most("mismatch_violations_and_breaches", bad, 0)
    judge.at_most("mismatch_failsafes", failsafes, 0)
    judge.at_most("mismatch_cells_estimate_worse", worse_cells, 0)


def _synth_run(shape: str, seed: int, folder: Path) -> dict[str, Any]:
    recording = folder / f"{shape}-{seed}.jsonl"
    handpilot = [sys.executable, "-m", "controller"]
    subprocess.run(
        [*handpilot, "synth", "--shape", shape, "--script", "full", "--seed", str(seed), "--out", str(recording),
         "--truth", str(folder / f"{shape}-{seed}.csv")],
        check=True, capture_output=True, cwd=ROOT,
    )  # fmt: skip
    done = subprocess.run(
        [*handpilot, "run", "--source", f"replay:{recording}", "--backend", f"sim:{simulator_seed(shape, seed)}",
         "--json-summary",
         "--status", "off", "--clock", "simulated", "--log", str(folder / f"{shape}-{seed}")],
        capture_output=True, text=True, cwd=ROOT,
    )  # fmt: skip
    lines = [line for line in done.stdout.splitlines() if line.startswith("{")]
    summary: dict[str, Any] = json.loads(lines[-1]) if lines else {"exit_code": done.returncode, "failsafe_reason":
                                                                    done.stderr.strip()[-200:]}  # fmt: skip
    return summary


def bench_synth(shapes: tuple[str, ...], seeds: int, jobs: int, judge: Judge) -> None:
    """Scripted synthetic-hand runs through the whole daemon, each on its own simulator seed: none may end in a
    geofence failsafe."""
    runs = list(itertools.product(shapes, range(seeds)))
    print(f"\nScripted synthetic hand (--script full), {len(shapes)} shapes x seeds 0-{seeds - 1}, replayed through "
          "handpilot run --backend sim:SEED, SEED each run's own (simulator_seed(shape, seed)):")  # fmt: skip
    for shape in shapes:
        print(f"  {shape}: " + ", ".join(f"{k} -> sim:{simulator_seed(shape, k)}" for k in range(seeds)))
    print()
    with tempfile.TemporaryDirectory() as tmp, ThreadPoolExecutor(max_workers=jobs) as pool:
        futures = [pool.submit(_synth_run, shape, seed, Path(tmp)) for shape, seed in runs]
        summaries = [f.result() for f in with_progress(futures, len(futures), "synthetic runs")]
    print("| shape | runs | flight complete | failsafes (reason) | tracking rmse min / median / max (cm) |")
    print("|---|---|---|---|---|")
    geofence = following = 0
    for shape in shapes:
        mine = [s for (name, _), s in zip(runs, summaries, strict=True) if name == shape]
        reasons = [s.get("failsafe_reason", "") for s in mine if s.get("failsafe_reason")]
        geofence += sum("flight volume" in r or "geofence" in r for r in reasons)
        following += sum("not following" in r or "opposes the command" in r for r in reasons)
        rmse = [s["tracking_rmse_m"] for s in mine if s.get("tracking_rmse_m") is not None]
        spread = f"{_spread_cm(rmse)}" if rmse else "-"
        print(f"| {shape} | {len(mine)} | {sum(s.get('exit_reason') == 'flight complete' for s in mine)} | "
              f"{len(reasons)} ({'; '.join(sorted(set(reasons))) or '-'}) | {spread} |")  # fmt: skip
    flown = [(run, s) for run, s in zip(runs, summaries, strict=True) if s.get("tracking_rmse_m") is not None]
    every = [s["tracking_rmse_m"] for _, s in flown]
    if every:
        worst = sorted(flown, key=lambda item: -item[1]["tracking_rmse_m"])[:5]
        print(f"\nTracking rmse over {len(every)} runs, each on its own simulator seed: {_spread_cm(every)} cm "
              f"(stdev {100 * statistics.pstdev(every):.2f} cm); worst: "
              + ", ".join(f"{shape} seed {k} (sim:{simulator_seed(shape, k)}) {100 * s['tracking_rmse_m']:.2f} cm"
                          for (shape, k), s in worst))  # fmt: skip
    for (shape, k), s in zip(runs, summaries, strict=True):
        if s.get("failsafe_reason"):
            print(f"  failsafe: {shape} seed {k} (sim:{simulator_seed(shape, k)}): {s['failsafe_reason']}")
    print(f"\n{geofence} of {len(runs)} runs ended in a geofence failsafe, {following} in one of the following guard "
          "(goal: none of either).")  # fmt: skip
    judge.at_most("synth_geofence_failsafes", geofence, 0)
    judge.at_most("synth_following_failsafes", following, 0)


def _spread_cm(values_m: list[float]) -> str:
    """min / median / max of rmse values, in cm."""
    return " / ".join(f"{100 * v:.2f}" for v in (min(values_m), statistics.median(values_m), max(values_m)))


def _floats(text: str) -> tuple[float, ...]:
    """A comma-separated list of numbers (empty: none), for argparse."""
    try:
        return tuple(float(part) for part in text.split(",") if part.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a comma-separated list of numbers (e.g. 0.001,0.002)"
        ) from None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", choices=("family", "drift", "mismatch", "synth"), default=None)
    parser.add_argument("--seeds", type=int, default=None,
                        help=f"how many simulator seeds for the drift part (default 10) and the mismatch part "
                             f"(default {MISMATCH_SEEDS})")  # fmt: skip
    parser.add_argument("--first-seed", type=int, default=1, help="the drift part's first seed (11: held-out draws)")
    parser.add_argument("--quick", action="store_true", help="one plan, two seeds, one shape: while developing")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes (drift) and parallel runs (synth)")
    default_sim = SimProfile()
    parser.add_argument("--drift-mps", type=float, default=default_sim.drift_mps,
                        help="the drift part's simulated drift std, m/s (backend.sim.drift_mps)")  # fmt: skip
    parser.add_argument("--drift-time-constant-s", type=float, default=default_sim.drift_time_constant_s,
                        help="its correlation time, s (backend.sim.drift_time_constant_s)")  # fmt: skip
    parser.add_argument("--drift-bias-mps", type=float, default=default_sim.drift_bias_mps,
                        help="a steady drift on top, m/s, direction drawn per flight (backend.sim.drift_bias_mps)")  # fmt: skip
    parser.add_argument("--speed-report-rounding", choices=("nearest", "toward_zero"),
                        default=default_sim.speed_report_rounding,
                        help="how the simulated Tello reports its speeds in whole dm/s, family, drift and mismatch parts "
                             "(backend.sim.speed_report_rounding)")  # fmt: skip
    parser.add_argument("--deadband-mps", type=float, default=default_sim.deadband_mps,
                        help="the simulator's rc deadband, m/s, family and drift parts (backend.sim.deadband_mps)")  # fmt: skip
    default_control = Profile().control
    parser.add_argument("--estimate-drift-std-mps", type=float, default=default_control.drift_std_mps,
                        help="the drift estimate's std, m/s, or with sizes their prior mean (control.drift_std_mps)")  # fmt: skip
    parser.add_argument("--estimate-drift-sizes-mps", type=_floats, default=default_control.drift_std_sizes_mps,
                        help="the drift stds the estimate weighs in flight, m/s, comma-separated "
                             "(control.drift_std_sizes_mps; empty: the std alone)")  # fmt: skip
    parser.add_argument("--estimate-drift-time-factors", type=_floats,
                        default=default_control.drift_time_constant_factors,
                        help="x control.drift_time_constant_s: the correlation times it weighs, comma-separated "
                             "(control.drift_time_constant_factors)")  # fmt: skip
    add_goal_arguments(parser)
    args = parser.parse_args()
    for flag, value in (("--seeds", args.seeds), ("--jobs", args.jobs)):
        if value is not None and value < 1:
            parser.error(f"{flag}: {value} is not a count; give 1 or more (see --help)")
    judge = Judge("tracking", args.goal)
    try:  # the drift estimate, as control.drift_* would set it
        estimating = _with_control(Profile(), drift_std_mps=args.estimate_drift_std_mps,
                                   drift_std_sizes_mps=args.estimate_drift_sizes_mps,
                                   drift_time_constant_factors=args.estimate_drift_time_factors)  # fmt: skip
        estimating = Profile.model_validate(estimating.model_dump())
    except ValidationError as exc:
        first = exc.errors()[0]
        flag = {"drift_std_mps": "--estimate-drift-std-mps", "drift_std_sizes_mps": "--estimate-drift-sizes-mps",
                "drift_time_constant_factors": "--estimate-drift-time-factors"}.get(str(first["loc"][1]) if len(first["loc"]) > 1 else "", "the drift estimate")  # fmt: skip
        parser.error(f"{flag}: {first['msg']} (see --help)")
    try:
        drifted = _with_sim(estimating, drift_mps=args.drift_mps, drift_time_constant_s=args.drift_time_constant_s,
                            drift_bias_mps=args.drift_bias_mps, deadband_mps=args.deadband_mps,
                            speed_report_rounding=args.speed_report_rounding)  # fmt: skip
        drifted = Profile.model_validate(drifted.model_dump())  # the flags checked as the profile checks them
    except ValidationError as exc:
        first = exc.errors()[0]
        parser.error(f"--{str(first['loc'][-1]).replace('_', '-')}: {first['msg']} (see --help)")
    profile = _with_sim(estimating, speed_report_rounding=args.speed_report_rounding)
    if args.only in (None, "family"):
        names = FAMILY_PLANS[:1] if args.quick else FAMILY_PLANS
        family = _with_sim(profile, deadband_mps=drifted.backend.sim.deadband_mps)
        bench_family({name: make_plan(shape_trajectory(name), profile) for name in names}, family, judge)
    if args.only in (None, "drift"):
        found = {name: make_plan(trajectory, profile) for name, trajectory in paths().items()}
        if args.quick:
            found = dict(list(found.items())[:2])
        count = 2 if args.quick else args.seeds or 10
        bench_drift(found, drifted, list(range(args.first_seed, args.first_seed + count)), args.jobs, judge)
    if args.only == "mismatch":  # (not in the default run: 1120 flights)
        found = {name: make_plan(trajectory, profile) for name, trajectory in paths().items()}
        if args.quick:
            found = dict(list(found.items())[:2])
        count = 1 if args.quick else args.seeds or MISMATCH_SEEDS
        bench_mismatch(found, profile, list(range(args.first_seed, args.first_seed + count)), args.jobs, judge)
    if args.only in (None, "synth"):
        bench_synth(SHAPES[:1] if args.quick else SHAPES, 2 if args.quick else SYNTH_SEEDS, args.jobs, judge)
    raise SystemExit(judge.verdict())


if __name__ == "__main__":
    main()
