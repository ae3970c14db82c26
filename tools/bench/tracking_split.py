"""Where the tracking error comes from: the drift-free error split into its parts, flight by flight.

    uv run python tools/bench/tracking_split.py                       # drift 0, seeds 91-100, every part
    uv run python tools/bench/tracking_split.py --drift-mps 0.002     # the default drift
    uv run python tools/bench/tracking_split.py --parts flown,no-filter --first-seed 1 --seeds 2
    uv run python tools/bench/tracking_split.py --drift-mps 0.002 --flights star:71,spiral:44   # chosen flights

The drift part's flights (tools/bench/tracking.py: the six synthetic shapes and the seed's four trajectories on the
default simulator, here with its drift set by ``--drift-mps``, default 0; or only the flights ``--flights`` names,
each ``path:seed``, then also listed one by one) are flown through the one flight loop (``fly_saved_plan``, what
``handpilot fly`` runs) once per part:

- ``flown``: as the loop flies them. The error (truth against plan, what the bench scores) is split per tick into
  what the loop believes (the estimate against the truth) and what it does (the estimate against the plan: the
  control error), that into the wobble (the excitation it aims at, against the plan) and the rest (the estimate
  against what it aims at); the estimate's error into the drift's (the simulator's drift integral against the
  drift filter's offset: what the reports left unlearnt) and the rest (the identified model's); and by phase (the
  identification hop, the plan, the settling after it) and by axis;
- ``no-filter``: the drift filter off (``control.drift_std_mps`` 0: the filter's prior reads nothing);
- ``no-wobble``: no excitation (``control.excitation_max_mps`` 0);
- ``true-gain``, ``true-timing``, ``true-plant``: an oracle's identification: once the identifier's flown model
  has moved (it still starts from the prior and flies the hop), its gain, its lag and delay, or all of it (gain,
  lag, delay, rc deadband, report rounding) are replaced by the simulator's own (read from the profile flown,
  ``backend.sim``): what a perfect identifier buys;
- ``true-gain-no-filter``, ``true-plant-no-filter``: the oracle and the filter off.

Each part's mean-square error over all ticks of all flights, as an rms and as a share of ``flown``'s: what
removing that source takes off (the parts interact, so the shares need not add up). The instrument reads the
truth from the simulator and pins models from its profile; nothing of it is in the loop it measures. It judges
what the drift bench judges of every flight it flies: no limit violation, no geofence breach, no failsafe.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import statistics
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np
from goals import Judge, add_goal_arguments
from planning import paths

from controller.flight.daemon import RunSummary
from controller.flight.fly import fly_saved_plan
from controller.messages import FlightPlan, FloatArray, Telemetry, Vector3
from controller.planning import estimator, identifier
from controller.planning.planner import make_plan
from controller.planning.tracker import tracked_plans
from controller.profile import Profile
from controller.report.progress import with_progress
from controller.sim import tello_physics

PARTS = (
    "flown",
    "no-filter",
    "no-wobble",
    "true-gain",
    "true-timing",
    "true-plant",
    "true-gain-no-filter",
    "true-plant-no-filter",
)
PINNED = {"true-gain": ("velocity_gain",), "true-timing": ("time_constant_s", "delay_s"),
          "true-gain-no-filter": ("velocity_gain",),
          "true-plant": ("velocity_gain", "time_constant_s", "delay_s", "deadband_mps", "speed_report_rounding"),
          "true-plant-no-filter": ("velocity_gain", "time_constant_s", "delay_s", "deadband_mps",
                                   "speed_report_rounding")}  # fmt: skip
SPLIT = ("total", "estimate", "drift", "model", "control", "wobble", "control_less_wobble", "hop", "plan", "settle",
         "x", "y", "z")  # fmt: skip
LABELS = {
    "total": "truth - plan (the bench's error)",
    "estimate": "  truth - estimate (what the loop believes)",
    "drift": "    of it: the drift's integral - the filter's offset",
    "model": "    of it: the rest (the identified model's)",
    "control": "  estimate - plan (the control error)",
    "wobble": "    aim - plan (the wobble)",
    "control_less_wobble": "    estimate - aim (the rest)",
    "hop": "  in the identification hop",
    "plan": "  in the plan",
    "settle": "  in the settling after it",
    "x": "  right",
    "y": "  forward",
    "z": "  up",
}


def _with(profile: Profile, section: str, **values: float) -> Profile:
    """The profile with ``backend.sim`` or ``control`` overridden, as HANDPILOT_* would."""
    if section == "sim":
        backend = profile.backend.model_copy(update={"sim": profile.backend.sim.model_copy(update=values)})
        return profile.model_copy(update={"backend": backend})
    return profile.model_copy(update={"control": profile.control.model_copy(update=values)})


_ADVANCE = identifier.PlantIdentifier.advance_model  # the identifier's own (a worker flies many parts in turn)


def _pin(profile: Profile, fields: tuple[str, ...]) -> None:
    """In this worker process, for the flights that follow: the identifier's flown model, each time it moves, gets
    the simulator's ``fields`` (none: the identifier's own)."""
    sim = profile.backend.sim
    # PlantModel field -> the simulator's value for it
    truth: dict[str, Any] = {"velocity_gain": sim.velocity_gain, "time_constant_s": sim.velocity_time_constant_s,
                             "delay_s": sim.command_delay_s, "deadband_mps": sim.deadband_mps,
                             "speed_report_rounding": sim.speed_report_rounding}  # fmt: skip

    def pinned(self: identifier.PlantIdentifier, t_s: float) -> None:
        _ADVANCE(self, t_s)
        self.model = dataclasses.replace(self.model, **{name: truth[name] for name in fields})

    identifier.PlantIdentifier.advance_model = pinned if fields else _ADVANCE  # type: ignore[method-assign]  # this worker's flights


def _at(plan: FlightPlan, t_s: FloatArray) -> FloatArray:
    """The plan's position at each ``t_s`` (linear between samples, held at the ends)."""
    return np.stack([np.interp(t_s, plan.t_s, plan.position_m[:, axis]) for axis in range(3)], axis=1)


def _flown_with_drift_truth(
    plan: FlightPlan, profile: Profile, backend: str
) -> tuple[RunSummary, dict[float, tuple[float, float]], dict[float, tuple[float, float]]]:
    """``fly_saved_plan`` with, at each instant the loop reads the simulator's truth (its tracked ticks), how far
    the simulator's drift has carried the drone (``drift_integral_m``), and at each tick the drift filter's offset
    the estimate adds (both horizontal, keyed by the time rounded to the microsecond). Read beside the loop;
    nothing of it flows back into the flight."""
    integrated: dict[float, tuple[float, float]] = {}
    offsets: dict[float, tuple[float, float]] = {}
    physics, estimate = tello_physics.TelloPhysics, estimator.PositionEstimator
    truth, observe = physics.truth, estimate.observe

    def read_truth(self: tello_physics.TelloPhysics) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        integrated[round(self.t_s, 6)] = self.drift_integral_m
        return truth(self)

    def observed(self: estimator.PositionEstimator, now_s: float, telemetry: Telemetry | None) -> Vector3:
        position = observe(self, now_s, telemetry)
        offsets[round(now_s, 6)] = self.drift.offset_m(now_s)
        return position

    physics.truth = read_truth  # type: ignore[method-assign]  # instrumented for this flight
    estimate.observe = observed  # type: ignore[method-assign]  # instrumented for this flight
    try:
        summary = fly_saved_plan(plan, profile, backend)
    finally:
        physics.truth = truth  # type: ignore[method-assign]  # put back
        estimate.observe = observe  # type: ignore[method-assign]  # put back
    return summary, integrated, offsets


def _drift_error(
    t_tracked: list[float], integrated: dict[float, tuple[float, float]], offsets: dict[float, tuple[float, float]]
) -> FloatArray:
    """Per tracked tick (times since the plan started, in order): the drift's integral less the filter's offset,
    (N, 3) (z: 0). The rows are paired in order, the n-th instant the truth was read with the n-th tracked tick,
    and the pairing is checked: the counts must agree, and every pair lie one shift apart (the plan's start on the
    clock, not known here: the first pair's), else SystemExit naming the tick where they part (a tick read but not
    tracked shifts every row after it)."""
    ticks = [t for t in sorted(integrated) if t in offsets]
    if len(ticks) != len(t_tracked):
        raise SystemExit(f"the drift's truth was read at {len(ticks)} ticks, the flight tracked {len(t_tracked)}")
    shift_s = np.asarray(ticks) - np.asarray(t_tracked)
    if len(ticks) and not np.allclose(shift_s, shift_s[0], rtol=0.0, atol=1e-5):
        off = int(np.argmax(np.abs(shift_s - shift_s[0]) > 1e-5))
        raise SystemExit(
            f"the drift's truth and the flight's tracked ticks part at tick {off}: read at {ticks[off]:.6f} s, "
            f"tracked at {t_tracked[off]:.6f} s into the plan (the plan started at {shift_s[0]:.6f} s)"
        )
    error = np.zeros((len(ticks), 3))
    for row, t in enumerate(ticks):
        (true_x, true_y), (offset_x, offset_y) = integrated[t], offsets[t]
        error[row, :2] = true_x - offset_x, true_y - offset_y
    return error


def _flight(part: str, name: str, seed: int, drift_mps: float) -> dict[str, Any]:
    """One flight of ``part`` (in a worker process): each split's sum of squared errors, the tick count, the score."""
    profile = _with(Profile(), "sim", drift_mps=drift_mps)
    if part.endswith("no-filter"):
        profile = _with(profile, "control", drift_std_mps=0.0)
    if part == "no-wobble":
        profile = _with(profile, "control", excitation_max_mps=0.0)
    _pin(profile, PINNED.get(part, ()))
    plan = make_plan(paths()[name], profile)
    summary, integrated, offsets = _flown_with_drift_truth(plan, profile, f"sim:{seed}")
    flown, score = summary.flown, summary.score
    if flown is None or score is None:
        raise SystemExit(f"{part}: {name} seed {seed} flew no plan ({summary.exit_reason or summary.failsafe_reason})")
    prepared = tracked_plans(plan, profile)  # the loop's first plan is flown with the hop (a drone not identified)
    aim = _at(prepared.hopped_aim, flown.t_s)
    hop_end_s = prepared.hopped.t_s[-1] - plan.t_s[-1]
    plan_end_s = prepared.hopped.t_s[-1]
    truth, estimate, planned = flown.flown_m, flown.estimate_m, flown.planned_m
    error = truth - planned
    in_hop, in_settle = flown.t_s < hop_end_s, flown.t_s > plan_end_s
    drift = _drift_error(flown.t_s.tolist(), integrated, offsets)
    squares = {
        "total": error,
        "estimate": truth - estimate,
        "drift": drift,
        "model": truth - estimate - drift,
        "control": estimate - planned,
        "wobble": aim - planned,
        "control_less_wobble": estimate - aim,
        "hop": error[in_hop],
        "plan": error[~in_hop & ~in_settle],
        "settle": error[in_settle],
        "x": error[:, :1],
        "y": error[:, 1:2],
        "z": error[:, 2:],
    }
    return {
        "ticks": len(flown.t_s),
        "squares": {key: float(np.sum(values * values)) for key, values in squares.items()},
        "rmse_m": score.tracking_rmse_m,
        "bad": score.limit_violations + score.geofence_breaches + bool(summary.failsafe_reason),
    }


def _print_flights(flights: list[tuple[str, int]], by_part: dict[str, list[dict[str, Any]]]) -> None:
    """Each chosen flight's rmse per part, and its estimate's error split into the drift's and the model's (cm)."""
    print("| flight | " + " | ".join(f"{part}: rmse / drift / model (cm)" for part in by_part) + " |")
    print("|---|" + "---|" * len(by_part))
    for row, (name, seed) in enumerate(flights):
        cells = []
        for results_of in by_part.values():
            result = results_of[row]
            drift, model = (100 * (result["squares"][key] / result["ticks"]) ** 0.5 for key in ("drift", "model"))
            cells.append(f"{100 * result['rmse_m']:.2f} / {drift:.2f} / {model:.2f}")
        print(f"| {name}:{seed} | " + " | ".join(cells) + " |")
    print()


def _flights(text: str) -> list[tuple[str, int]]:
    """``path:seed,...`` (argparse): the drift part's paths by name, each with its simulator seed."""
    known, chosen = paths(), []
    for item in (part.strip() for part in text.split(",")):
        name, _, seed = item.rpartition(":")
        if name not in known or not seed.strip().isdigit():
            raise argparse.ArgumentTypeError(
                f"{item!r} is not path:seed; the paths are {', '.join(known)} (e.g. star:71)"
            )
        chosen.append((name, int(seed)))
    return chosen


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--parts", default=",".join(PARTS), help=f"comma-separated, of {', '.join(PARTS)}")
    parser.add_argument(
        "--drift-mps", type=float, default=0.0, help="the simulator's drift std (backend.sim.drift_mps)"
    )
    parser.add_argument("--first-seed", type=int, default=91)
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--flights", type=_flights, default=None,
                        help="only these flights, comma-separated path:seed (e.g. star:71,spiral:44), in place of "
                             "every path x --seeds; each is listed")  # fmt: skip
    add_goal_arguments(parser)
    args = parser.parse_args()
    parts = [part.strip() for part in args.parts.split(",") if part.strip()]
    unknown = [part for part in parts if part not in PARTS]
    if unknown or not parts:
        parser.error(f"--parts: {', '.join(unknown) or 'none given'}: choose from {', '.join(PARTS)}")
    if args.seeds < 1 or args.jobs < 1 or args.drift_mps < 0.0:
        parser.error("--seeds and --jobs count from 1, --drift-mps is at least 0 (see --help)")
    judge = Judge("tracking_split", args.goal)
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    flights = args.flights or list(itertools.product(paths(), seeds))
    runs = [(part, name, seed) for part in parts for name, seed in flights]
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        futures = [pool.submit(_flight, part, name, seed, args.drift_mps) for part, name, seed in runs]
        results = [f.result() for f in with_progress(futures, len(futures), "flights")]
    by_part: dict[str, list[dict[str, Any]]] = {part: [] for part in parts}
    for (part, _, _), result in zip(runs, results, strict=True):
        by_part[part].append(result)
    chosen = ", ".join(f"{name}:{seed}" for name, seed in flights) if args.flights else (
        f"seeds {seeds[0]}-{seeds[-1]}, {len(paths())} paths")  # fmt: skip
    print(f"Drift {args.drift_mps:g} m/s, {chosen}: rms over every tick of every flight (cm), and its mean square's "
          "share of the flown total.\n")  # fmt: skip
    flown_total = None
    if "flown" in by_part:
        flown = by_part["flown"]
        ticks = sum(r["ticks"] for r in flown)
        flown_total = sum(r["squares"]["total"] for r in flown) / ticks
        print("| split (part flown) | rms (cm) | share |")
        print("|---|---|---|")
        for key in SPLIT:
            value = sum(r["squares"][key] for r in flown) / ticks
            print(f"| {LABELS[key]} | {100 * value**0.5:.3f} | {value / flown_total:.2f} |")
        print()
    print("| part | mean rmse (cm) | worst | rms over ticks (cm) | share of flown |")
    print("|---|---|---|---|---|")
    bad = 0
    for part, results_of in by_part.items():
        ticks = sum(r["ticks"] for r in results_of)
        value = sum(r["squares"]["total"] for r in results_of) / ticks
        rmse = [r["rmse_m"] for r in results_of]
        share = f"{value / flown_total:.2f}" if flown_total else "-"
        print(f"| {part} | {100 * statistics.mean(rmse):.2f} | {100 * max(rmse):.2f} | {100 * value**0.5:.3f} | "
              f"{share} |")  # fmt: skip
        bad += sum(r["bad"] for r in results_of)
    print()
    if args.flights:
        _print_flights(flights, by_part)
    judge.at_most("split_violations_breaches_failsafes", bad, 0)
    raise SystemExit(judge.verdict())


if __name__ == "__main__":
    main()
