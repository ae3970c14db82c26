"""Is the drift estimate honest about itself? Its error against its own posterior spread, report by report.

    uv run python tools/bench/drift_calibration.py                        # zigzag and star, seeds 71-100
    uv run python tools/bench/drift_calibration.py --paths star --first-seed 93 --seeds 1

Each flight (the drift part's paths of tools/bench/tracking.py on the default simulator, drift 0.002 m/s, through
the one flight loop, ``fly_saved_plan``) records, at every report the drift filter reads, the simulator's truth at
that instant (its noise-free ground velocity and its drift) beside what the filter read the report against (the
modelled response and the report's std before its rounding) and the filter's posterior after it (mean and std, per
horizontal axis). Printed:

- the drift's calibration: (true drift - posterior mean) / posterior std over every report and axis, its rms (1 for
  an honest posterior; above: the filter is surer than it should be) and its share beyond 2 (Gaussian: 0.046); by
  the time since the flight's first report (the first are read with the identifier's first fits);
- the reports' honesty: the model's error at each report (the truth less the modelled response less the true
  drift) with the report's own noise (the simulator's ``velocity_noise_mps``), squared, over the variance the filter
  read the report with (1 when the filter's noise is the truth's; above: the report says less than the filter
  believes), by the modelled speed;
- the model's error regressed on the modelled speed (a gain error) and on its rate of change (a lead or lag).

The instrument reads the truth from the simulator; nothing of it is in the loop it measures. It judges the drift's
calibration rms (at most 1.5: an estimate more than half again surer than its error) and every flight's safety
(no limit violation, no geofence breach, no failsafe).
"""

from __future__ import annotations

import argparse
import itertools
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np
from goals import Judge, add_goal_arguments
from planning import paths

from controller.flight.fly import fly_saved_plan
from controller.messages import Vector3
from controller.planning import drift_filter, estimator
from controller.planning.planner import make_plan
from controller.planning.quantised import RULES
from controller.profile import Profile
from controller.report.progress import with_progress
from controller.sim import tello_physics

EARLY_S = 4.0  # the reports before this, from the flight's first, are the early ones: the hop and the plan's start
SPEED_EDGES_MPS = (0.0, 0.05, 0.15, 0.3, np.inf)


def _recorded_flight(name: str, seed: int) -> dict[str, Any]:
    """One flight (in a worker process) with the truth and the filter's posterior at each report it read: rows of
    (t, modelled x, y, noise x, y, true velocity x, y, true drift x, y, mean x, y, std x, y) and the score."""
    truth: dict[float, tuple[float, float, float, float]] = {}
    sample = tello_physics.TelloPhysics.state_fields

    def sampled(self: tello_physics.TelloPhysics, t_s: float) -> dict[str, tello_physics.StateValue]:
        fields = sample(self, t_s)
        (_, _, _), (vx, vy, _) = self.truth()
        drift = self.drift_velocity_mps  # the simulator's own drift: the truth this instrument reads
        truth[round(t_s, 6)] = (vx, vy, drift[0], drift[1])
        return fields

    reads: list[tuple[float, tuple[float, float], tuple[float, float]]] = []
    reading = estimator.PositionEstimator.drift_reading

    def recorded(
        self: estimator.PositionEstimator, t_s: float, reported: Vector3, distrusted: tuple[bool, bool, bool]
    ) -> estimator.DriftReading | None:
        found = reading(self, t_s, reported, distrusted)
        if found is not None:
            reads.append((found[0], found[1], found[3]))
        return found

    posterior: list[tuple[float, float, float, float]] = []
    update = drift_filter.DriftFilter.update

    def updated(
        self: drift_filter.DriftFilter,
        modelled_mps: Sequence[float],
        reported_mps: Sequence[float],
        noise_mps: Sequence[float],
        rule: str = RULES[0],
    ) -> float:
        evidence = update(self, modelled_mps, reported_mps, noise_mps, rule)
        _, _, _, mean_x, mean_y = self.published
        posterior.append((mean_x, mean_y, *self.std_mps()))
        return evidence

    tello_physics.TelloPhysics.state_fields = sampled  # type: ignore[method-assign]  # instrumented for this flight
    estimator.PositionEstimator.drift_reading = recorded  # type: ignore[method-assign]  # instrumented for this flight
    drift_filter.DriftFilter.update = updated  # type: ignore[method-assign]  # instrumented for this flight
    try:
        profile = Profile()
        summary = fly_saved_plan(make_plan(paths()[name], profile), profile, f"sim:{seed}")
    finally:
        tello_physics.TelloPhysics.state_fields = sample  # type: ignore[method-assign]  # put back
        estimator.PositionEstimator.drift_reading = reading  # type: ignore[method-assign]  # put back
        drift_filter.DriftFilter.update = update  # type: ignore[method-assign]  # put back
    score = summary.score
    if score is None:
        raise SystemExit(f"{name} seed {seed} flew no plan ({summary.exit_reason or summary.failsafe_reason})")
    rows = [[t_s, *modelled, *noise, *truth[round(t_s, 6)], *after]
            for (t_s, modelled, noise), after in zip(reads, posterior, strict=True)]  # fmt: skip
    return {
        "rows": np.array(rows).reshape(-1, 13),
        "rmse_m": score.tracking_rmse_m,
        "bad": score.limit_violations + score.geofence_breaches + bool(summary.failsafe_reason),
    }


def modelled_rate(rows: np.ndarray, axis: int) -> np.ndarray:
    """The modelled speed's rate of change on ``axis`` at each report, flight by flight (``rows`` holds one flight's
    reports after another's; a flight starts where the time goes back), so no flight's end is differenced with the
    next one's start."""
    starts = np.flatnonzero(np.diff(rows[:, 0]) < 0.0) + 1
    return np.concatenate([np.gradient(flight[:, 1 + axis], flight[:, 0]) if len(flight) > 1 else np.zeros(len(flight))
                           for flight in np.split(rows, starts)])  # fmt: skip


def _table(rows: np.ndarray, starts_s: np.ndarray, noise_mps: float) -> tuple[float, list[str]]:
    """The calibration's lines and its rms over every report and axis."""
    lines = ["| reports | count | drift z rms | share beyond 2 | (model error^2 + noise^2) / variance read |",
             "|---|---|---|---|---|"]  # fmt: skip
    z = np.concatenate([(rows[:, 7 + a] - rows[:, 9 + a]) / rows[:, 11 + a] for a in (0, 1)])
    error = np.concatenate([rows[:, 5 + a] - rows[:, 1 + a] - rows[:, 7 + a] for a in (0, 1)])
    noise = np.concatenate([rows[:, 3 + a] for a in (0, 1)])
    speed = np.abs(np.concatenate([rows[:, 1 + a] for a in (0, 1)]))
    flown_s = np.concatenate([rows[:, 0] - starts_s, rows[:, 0] - starts_s])
    ratio = (error**2 + noise_mps**2) / noise**2
    read = np.isfinite(noise)
    groups = [("all", read), (f"the first {EARLY_S:g} s", read & (flown_s < EARLY_S)),
              (f"after {EARLY_S:g} s", read & (flown_s >= EARLY_S))]  # fmt: skip
    groups += [(f"modelled speed {low:g}-{high:g} m/s", read & (speed >= low) & (speed < high))
               for low, high in itertools.pairwise(SPEED_EDGES_MPS)]  # fmt: skip
    for label, chosen in groups:
        if chosen.any():
            lines.append(f"| {label} | {int(chosen.sum())} | {np.sqrt(np.mean(z[chosen] ** 2)):.2f} | "
                         f"{np.mean(np.abs(z[chosen]) > 2):.3f} | {np.mean(ratio[chosen]):.2f} |")  # fmt: skip
    rate = np.concatenate([modelled_rate(rows, a) for a in (0, 1)])
    design = np.column_stack([speed * np.sign(np.concatenate([rows[:, 1 + a] for a in (0, 1)])), rate])
    late = read & (flown_s >= EARLY_S)
    (gain_share, lead_s), *_ = np.linalg.lstsq(design[late], error[late], rcond=None)
    lines.append("")
    lines.append(f"The model's error after {EARLY_S:g} s, regressed: {100 * gain_share:+.2f} % of the modelled speed "
                 f"(a gain error), {1000 * -lead_s:+.1f} ms x its rate of change (+: the model leads the drone).")  # fmt: skip
    return float(np.sqrt(np.mean(z[read] ** 2))), lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--paths", default="zigzag,star", help="comma-separated names of the drift part's paths")
    parser.add_argument("--first-seed", type=int, default=71)
    parser.add_argument("--seeds", type=int, default=30)
    parser.add_argument("--jobs", type=int, default=2)
    add_goal_arguments(parser)
    args = parser.parse_args()
    names = [name.strip() for name in args.paths.split(",") if name.strip()]
    unknown = [name for name in names if name not in paths()]
    if unknown or not names:
        parser.error(f"--paths: {', '.join(unknown) or 'none given'}: choose from {', '.join(paths())}")
    if args.seeds < 1 or args.jobs < 1:
        parser.error("--seeds and --jobs count from 1 (see --help)")
    judge = Judge("drift_calibration", args.goal)
    runs = list(itertools.product(names, range(args.first_seed, args.first_seed + args.seeds)))
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        futures = [pool.submit(_recorded_flight, name, seed) for name, seed in runs]
        results = [f.result() for f in with_progress(futures, len(futures), "flights")]
    rows = np.concatenate([r["rows"] for r in results])
    starts = np.concatenate([np.full(len(r["rows"]), r["rows"][0, 0] if len(r["rows"]) else 0.0) for r in results])
    z_rms, lines = _table(rows, starts, Profile().backend.sim.velocity_noise_mps)
    rmse = [r["rmse_m"] for r in results]
    print(f"{', '.join(names)}, seeds {args.first_seed}-{args.first_seed + args.seeds - 1} ({len(results)} flights, "
          f"mean rmse {100 * np.mean(rmse):.2f} cm, worst {100 * max(rmse):.2f} cm), the default simulator:\n")  # fmt: skip
    print("\n".join(lines))
    worst = sorted(zip(rmse, runs, results, strict=True), key=lambda item: -item[0])[:3]
    for flown_rmse, (name, seed), result in worst:
        r = result["rows"]
        z = np.concatenate([(r[:, 7 + a] - r[:, 9 + a]) / r[:, 11 + a] for a in (0, 1)])
        print(f"  {name} seed {seed}: {100 * flown_rmse:.2f} cm, drift z rms {np.sqrt(np.mean(z**2)):.2f}, true drift "
              f"rms {1000 * np.sqrt(np.mean(r[:, 7:9] ** 2)):.2f} mm/s, posterior std {1000 * np.mean(r[:, 11:13]):.2f} "
              "mm/s on average")  # fmt: skip
    print()
    judge.at_most("drift_calibration_z_rms", z_rms, 1.5)
    judge.at_most("drift_calibration_violations_breaches_failsafes", sum(r["bad"] for r in results), 0)
    raise SystemExit(judge.verdict())


if __name__ == "__main__":
    main()
