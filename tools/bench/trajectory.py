"""Benchmark of the 3-D trajectory stage against the synthetic hand's ground truth, side by side with the seed.

    uv run python tools/bench/trajectory.py            # everything (about 2 minutes on 2 cores)
    uv run python tools/bench/trajectory.py --quick    # one seed, fewer cases
    uv run python tools/bench/trajectory.py --only smoothers|timing|poses|parameters|varied|hands

Six parts, each printed as a markdown table (docs/trajectory.md quotes them):
1. poses: synthetic recordings (shapes at 0.4/0.6/0.8 m, 1.5 px noise, 5% dropouts, the hand matched
   or 10% larger than the model) through pose + path + smoothing, ours (PnP) and the seed's method,
   error against the truth in cm: rmse (metric) and shape rmse (after the best similarity alignment).
2. smoothers: each smoother alone on the TRUE paths (no pose estimation) sampled at 30 fps, without
   noise and with noise like PnP's (x, y 1 mm, depth 6 mm): how far each smoothed path is from the truth.
3. timing: smoothing plus diagnostics of a 60 s path at 30 fps (the issue's budget: 20 ms).
4. parameters: the rts jerk and spline factor sweep behind the defaults, on part 1's PnP paths.
5. varied: hands that are not the model PnP assumes (synth --hand-variation 0.15: each seed its own
   finger lengths and palm shape) drawing the six shapes and the source thesis's four captured hand
   motions (../shared/data/trajectories/seed-thesis, scaled to 0.25 m at 0.6 m), 8 seeds each, 1.5 px
   noise, 5% dropouts, the default profile's pipeline: shape rmse median <= 0.8 cm, p90 <= 1.2 cm
   (issue 17); exit 1 when missed.
6. hands: a diagnosis of part 5 (3 seeds): the same recordings read against the varied hand's true
   open hand, the model open hand, frame by frame as the hand reader reads them, and as shipped
   (solved again against the hand the whole drawing teaches).

Goals (judged, exit 1 on a miss; tools/bench/goals.py): our shape error at most half the seed's (median
ratio, matched hand); the profile's smoothing plus diagnostics of 60 s within the 20 ms budget; varied
hands' shape rmse median <= 0.8 cm and 90th percentile <= 1.2 cm (part 5). ``--only smoothers``, ``parameters``
or ``hands`` prints its table and judges nothing: it says so and exits 0.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Iterable
from dataclasses import replace
from pathlib import Path
from typing import get_args

import numpy as np
from goals import Judge, add_goal_arguments  # tools/bench/goals.py, beside this script

from controller.choices import PoseMethod, Smoothing
from controller.hands.hand_body import body_landmarks_m, varied_body
from controller.hands.hand_model import OPEN_PALM, hand_landmarks_m
from controller.messages import FloatArray, HandFrame, Trajectory, frozen_array
from controller.perception.camera import CameraModel
from controller.perception.recording import RecordingHeader
from controller.profile import Profile, TrajectoryProfile
from controller.shared_data import SHARED_DATA
from controller.sim.synthetic_hand import SHAPES, shape_path, synthesize
from controller.sim.world_error import MEDIAPIPE_WORLD_ERROR
from controller.trajectory.diagnostics import ridge_degree_table, smoothing_residuals, truth_errors
from controller.trajectory.hand_reader import HandReader
from controller.trajectory.handpose import estimate_hand_pose
from controller.trajectory.palm_shape import OpenHandEstimator, in_palm_frame
from controller.trajectory.path import PathRecorder
from controller.trajectory.pipeline import detect_test, poses_to_path
from controller.trajectory.smoothing import smooth, smooth_positions

CAMERA = CameraModel.from_fov(640, 480, 60.0)
DEPTHS = ((0.4, 0.15), (0.6, 0.25), (0.8, 0.30))  # (distance from the camera, path size) in metres
METHODS: tuple[PoseMethod, ...] = get_args(PoseMethod)  # ours (pnp), the seed's
SMOOTHERS: tuple[Smoothing, ...] = get_args(Smoothing)
JUDGED_PARTS = ("poses", "timing", "varied")  # the parts with goals; smoothers, parameters and hands print tables
PROFILE = Profile()  # the matched hand (hand_size_scale 1); each recording read by its own HandReader, as in flight


def _cm(values: Iterable[float]) -> str:
    data = [100.0 * v for v in values]
    return f"{statistics.median(data):.2f} / {max(data):.2f}"


def bench_poses(seeds: list[int], shapes: tuple[str, ...], judge: Judge) -> None:
    """Part 1: whole pipeline from synthetic recordings, ours vs the seed's method."""
    rows: dict[tuple[str, float], dict[str, list[float]]] = {}
    for shape in shapes:
        for depth, size in DEPTHS:
            t_s, points = shape_path(shape, duration_s=6.0, depth_m=depth, size_m=size)
            for hand_scale in (1.0, 1.1):
                for seed in seeds:
                    result = synthesize(
                        t_s, points, camera=CAMERA, hand_scale=hand_scale, noise_px=1.5, dropout=0.05, seed=seed
                    )
                    header = RecordingHeader(
                        camera=CAMERA, extra={"pose_intervals": [list(p) for p in result.pose_intervals]}
                    )
                    _, test = detect_test(header, "header")
                    cell = rows.setdefault((shape, hand_scale), {})
                    for method in METHODS:
                        recorder, _ = poses_to_path(result.frames, CAMERA, test, method, HandReader(PROFILE))
                        raw = recorder.finish(TrajectoryProfile(method=method))
                        for smoothing in SMOOTHERS:
                            profile = TrajectoryProfile(method=method, smoothing=smoothing)
                            smoothed = smooth(raw, profile, ray=False if method == "seed" else None)
                            errors = truth_errors(
                                np.asarray(smoothed.t_s),
                                np.asarray(smoothed.position_m),
                                result.truth_t_s,
                                result.truth_m,
                            )
                            cell.setdefault(f"{method}-{smoothing}-rmse", []).append(errors.rmse_m)
                            cell.setdefault(f"{method}-{smoothing}-shape", []).append(errors.shape_rmse_m)
    print("\n### Pose + path + smoothing against the truth (cm, median / max over depths 0.4-0.8 m and seeds)\n")
    print(
        "| shape | hand | ours rts rmse | ours rts shape | ours ridge shape | ours spline shape | seed ridge shape | seed rts shape | ours/seed shape |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    totals: dict[str, list[float]] = {}
    for (shape, hand_scale), cell in rows.items():
        ratio = [a / b for a, b in zip(cell["pnp-rts-shape"], cell["seed-ridge-shape"], strict=True)]
        for key, values in cell.items():
            totals.setdefault(f"{hand_scale}-{key}", []).extend(values)
        totals.setdefault(f"{hand_scale}-ratio", []).extend(ratio)
        print(
            f"| {shape} | x{hand_scale:g} | {_cm(cell['pnp-rts-rmse'])} | {_cm(cell['pnp-rts-shape'])} | "
            f"{_cm(cell['pnp-ridge-shape'])} | {_cm(cell['pnp-spline-shape'])} | {_cm(cell['seed-ridge-shape'])} | "
            f"{_cm(cell['seed-rts-shape'])} | {statistics.median(ratio):.2f} |"
        )
    for hand_scale in (1.0, 1.1):
        t = totals
        print(
            f"| **all** | x{hand_scale:g} | {_cm(t[f'{hand_scale}-pnp-rts-rmse'])} | {_cm(t[f'{hand_scale}-pnp-rts-shape'])} | "
            f"{_cm(t[f'{hand_scale}-pnp-ridge-shape'])} | {_cm(t[f'{hand_scale}-pnp-spline-shape'])} | "
            f"{_cm(t[f'{hand_scale}-seed-ridge-shape'])} | {_cm(t[f'{hand_scale}-seed-rts-shape'])} | "
            f"{statistics.median(t[f'{hand_scale}-ratio']):.2f} |"
        )
    judge.at_most("ours_over_seed_shape_median", statistics.median(totals["1.0-ratio"]), 0.5)


def bench_parameters(seeds: list[int], shapes: tuple[str, ...]) -> None:
    """Part 4: the smoothing parameter sweep behind the defaults (PnP raw paths as in part 1, matched hand)."""
    cases = []
    for shape in shapes:
        for depth, size in DEPTHS:
            t_s, points = shape_path(shape, duration_s=6.0, depth_m=depth, size_m=size)
            for seed in seeds:
                result = synthesize(t_s, points, camera=CAMERA, noise_px=1.5, dropout=0.05, seed=seed)
                header = RecordingHeader(
                    camera=CAMERA, extra={"pose_intervals": [list(p) for p in result.pose_intervals]}
                )
                _, test = detect_test(header, "header")
                recorder, _ = poses_to_path(result.frames, CAMERA, test, "pnp", HandReader(PROFILE))
                cases.append((recorder.finish(TrajectoryProfile()), result))
    settings: list[tuple[Smoothing, dict[str, float]]] = [
        ("rts", {"rts_process_noise_mps3": q}) for q in (0.3, 1.0, 3.0, 10.0, 30.0, 100.0)
    ]
    settings += [("spline", {"spline_smoothing": f}) for f in (0.5, 1.0, 2.0)]
    print("\n### Smoothing parameters on the pose benchmark's paths (rmse cm, mean / max; matched hand)\n")
    sharp = []
    for depth, size in DEPTHS:
        t_s, truth = _sharp_zigzag(depth, size)
        for seed in seeds:
            noise = np.random.default_rng(seed).normal(0.0, 1.0, truth.shape) * np.array([0.001, 0.001, 0.006])
            sharp.append((t_s, truth, truth + noise))
    print("| smoothing | parameter | rmse mean / max | star | spiral | zigzag-sharp (true path + 1/1/6 mm noise) |")
    print("|---|---|---|---|---|---|")
    for smoothing, values in settings:
        profile = TrajectoryProfile.model_validate({"smoothing": smoothing, **values})
        errors: dict[str, list[float]] = {}
        for (raw, result), shape in zip(
            cases, [c for c in shapes for _ in range(len(DEPTHS) * len(seeds))], strict=True
        ):
            smoothed = smooth(raw, profile)
            e = truth_errors(
                np.asarray(smoothed.t_s), np.asarray(smoothed.position_m), result.truth_t_s, result.truth_m
            )
            errors.setdefault(shape, []).append(e.rmse_m)
        every = [v for values_ in errors.values() for v in values_]
        name, value = next(iter(values.items()))
        star = statistics.mean(errors.get("star", [float("nan")]))
        spiral = statistics.mean(errors.get("spiral", [float("nan")]))
        sharp_error = statistics.mean(
            float(np.sqrt(np.mean(np.sum((smooth_positions(t, noisy, profile) - truth) ** 2, axis=1))))
            for t, truth, noisy in sharp
        )
        print(
            f"| {smoothing} | {name} = {value:g} | {100 * statistics.mean(every):.2f} / {100 * max(every):.2f} | "
            f"{100 * star:.2f} | {100 * spiral:.2f} | {100 * sharp_error:.2f} |"
        )


def _sampled(shape: str, depth: float, size: float) -> tuple[FloatArray, FloatArray]:
    t_s, points = shape_path(shape, duration_s=6.0, depth_m=depth, size_m=size)
    frames = np.arange(0.0, t_s[-1] + 1e-9, 1.0 / 30.0)
    return frames, np.column_stack([np.interp(frames, t_s, points[:, a]) for a in range(3)])


def _sharp_zigzag(depth: float, size: float) -> tuple[FloatArray, FloatArray]:
    """A zig-zag drawn at constant speed straight through its corners: the hardest turns a hand makes."""
    half = size / 2.0
    xs = np.linspace(-half, half, 6)
    corners = np.column_stack([xs, 0.6 * half * np.array([-1, 1, -1, 1, -1, 1]), depth + 0.4 * xs])
    lengths = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(corners, axis=0), axis=1))])
    t_s = np.arange(0.0, 5.0 + 1e-9, 1.0 / 30.0)
    along = lengths[-1] * t_s / 5.0
    return t_s, np.column_stack([np.interp(along, lengths, corners[:, a]) for a in range(3)])


def bench_smoothers(seeds: list[int], shapes: tuple[str, ...]) -> None:
    """Part 2: each smoother alone on true paths, clean and with PnP-like noise."""
    sigma_m = np.array([0.001, 0.001, 0.006])
    print("\n### Smoothers alone on the true paths at 30 fps (cm from the truth, median / max over depths and seeds)\n")
    print("| shape | noise | ridge (seed: degree 7, 1e-10) | spline | rts (default) |")
    print("|---|---|---|---|---|")
    cases = [*shapes, "zigzag-sharp"]
    for shape in cases:
        for noisy in (False, True):
            errors: dict[str, list[float]] = {s: [] for s in SMOOTHERS}
            for depth, size in DEPTHS:
                t_s, truth = _sharp_zigzag(depth, size) if shape == "zigzag-sharp" else _sampled(shape, depth, size)
                for seed in seeds if noisy else seeds[:1]:
                    noise = np.random.default_rng(seed).normal(0.0, 1.0, truth.shape) * sigma_m if noisy else 0.0
                    observed = truth + noise
                    for smoothing in SMOOTHERS:
                        fitted = smooth_positions(t_s, observed, TrajectoryProfile(smoothing=smoothing))
                        errors[smoothing].append(float(np.sqrt(np.mean(np.sum((fitted - truth) ** 2, axis=1)))))
            label = "1/1/6 mm" if noisy else "none"
            print(f"| {shape} | {label} | " + " | ".join(_cm(errors[s]) for s in SMOOTHERS) + " |")


def bench_timing(repeats: int, judge: Judge) -> None:
    """Part 3: smoothing plus diagnostics of 60 s at 30 fps."""
    t_s = np.arange(1800) / 30.0
    truth = np.column_stack([0.1 * np.sin(t_s), 0.1 * np.sin(0.7 * t_s), 0.6 + 0.05 * np.cos(0.3 * t_s)])
    noisy = truth + np.random.default_rng(0).normal(0.0, 1.0, truth.shape) * np.array([0.001, 0.001, 0.006])
    raw = Trajectory(frozen_array(t_s), frozen_array(noisy), normal=frozen_array(np.tile([0.0, 0.0, -1.0], (1800, 1))))
    print("\n### Smoothing + diagnostics, 60 s at 30 fps (1800 samples), ms (median of runs; budget 20 ms)\n")
    print("| smoothing | smooth | + diagnostics (ridge degrees 2-9, residuals) | total |")
    print("|---|---|---|---|")
    for smoothing in SMOOTHERS:
        profile = TrajectoryProfile(smoothing=smoothing)
        smooth_ms, total_ms = [], []
        for _ in range(repeats):
            start = time.perf_counter()
            smoothed = smooth(raw, profile)
            middle = time.perf_counter()
            ridge_degree_table(noisy)
            smoothing_residuals(noisy, np.asarray(smoothed.position_m))
            end = time.perf_counter()
            smooth_ms.append(1000 * (middle - start))
            total_ms.append(1000 * (end - start))
        s, total = statistics.median(smooth_ms), statistics.median(total_ms)
        print(f"| {smoothing} | {s:.1f} | {total - s:.1f} | {total:.1f} |")
        if smoothing == TrajectoryProfile().smoothing:
            judge.at_most("smooth_and_diagnose_60s_ms", total, 20.0, " ms")
    t_path, points = shape_path("circle")
    hands = [
        f.hand for f in synthesize(t_path, points, camera=CAMERA, noise_px=1.5, seed=1).frames if f.hand is not None
    ]
    pose_ms = []
    for hand in hands * 3:
        start = time.perf_counter()
        estimate_hand_pose(hand, CAMERA, 0.0)
        pose_ms.append(1000 * (time.perf_counter() - start))
    print(f"\nestimate_hand_pose (PnP) per frame: median {statistics.median(pose_ms):.2f} ms, "
          f"p99 {float(np.percentile(pose_ms, 99)):.2f} ms over {len(pose_ms)} frames")  # fmt: skip


SEED_DIR = SHARED_DATA / "trajectories" / "seed-thesis"
VARIED_GOALS_M = (0.008, 0.012)  # shape rmse: median, 90th percentile


def real_motions(size_m: float = 0.25, depth_m: float = 0.6) -> dict[str, tuple[FloatArray, FloatArray]]:
    """The thesis's captured hand motions as metric camera-frame paths of ``size_m`` at ``depth_m`` (found ones only)."""
    from controller.planning.seed_paths import SEED_THESIS_FILES, load_seed_trajectory

    motions = {}
    for name in SEED_THESIS_FILES:
        if (SEED_DIR / name).is_file():
            path = load_seed_trajectory(SEED_DIR / name)
            t_s, points = np.asarray(path.t_s), np.asarray(path.position_m)
            centred = points - points.mean(axis=0)
            metric = centred * size_m / float(np.ptp(centred[:, :2], axis=0).max())
            motions["seed " + name.removesuffix(".csv").removesuffix("_data")] = (
                t_s - t_s[0],
                metric + np.array([0.0, 0.0, depth_m]),
            )
    return motions


def _without_world(frames: list[HandFrame]) -> list[HandFrame]:
    """The frames with MediaPipe's world landmarks taken away: PnP falls back to the model hand's palm."""
    return [replace(f, hands=tuple(replace(h, world_m=None) for h in f.hands)) for f in frames]


def bench_varied(seeds: list[int], shapes: tuple[str, ...], judge: Judge, spread: float = 0.15) -> None:
    """Part 5: varied hands through the default pipeline, judged against issue 17's goals.

    Three readings of each hand: world landmarks with the errors MediaPipe's have (world_error.py,
    measured on the shared videos; what the daemon meets, judged), the varied hand's exact world
    landmarks (a landmarker that measured the hand perfectly), and none (PnP then assumes the model
    hand's palm, which this hand does not have).
    """
    paths = {shape: shape_path(shape, duration_s=6.0, depth_m=0.6, size_m=0.25) for shape in shapes}
    paths.update(real_motions())
    profile = TrajectoryProfile()
    readings_of = ("mediapipe-like", "exact", "model palm")
    per_path: dict[str, dict[str, list[float]]] = {}
    for name, (t_s, points) in paths.items():
        for seed in seeds:
            for world_error in (MEDIAPIPE_WORLD_ERROR, None):
                result = synthesize(
                    t_s, points, camera=CAMERA, noise_px=1.5, dropout=0.05, seed=seed, hand_variation=spread,
                    world_error=world_error,
                )  # fmt: skip
                header = RecordingHeader(
                    camera=CAMERA, extra={"pose_intervals": [list(p) for p in result.pose_intervals]}
                )
                _, test = detect_test(header, "header")
                variants = (
                    (("mediapipe-like", result.frames),)
                    if world_error is not None
                    else (("exact", result.frames), ("model palm", _without_world(result.frames)))
                )
                for reading, frames in variants:
                    recorder, _ = poses_to_path(frames, CAMERA, test, profile.method, HandReader(PROFILE))
                    smoothed = smooth(recorder.finish(profile), profile)
                    errors = truth_errors(
                        np.asarray(smoothed.t_s), np.asarray(smoothed.position_m), result.truth_t_s, result.truth_m
                    )
                    per_path.setdefault(name, {}).setdefault(reading, []).append(errors.shape_rmse_m)
    print(f"\n### Varied hands (--hand-variation {spread:g}), default pipeline: shape rmse, cm\n")
    print("| path | world landmarks as MediaPipe's err: median | 90th pct | max | exact world landmarks: median / 90th pct "
          "| none (model palm): median / 90th pct |")  # fmt: skip
    print("|---|---|---|---|---|---|")
    every: dict[str, list[float]] = {reading: [] for reading in readings_of}
    for name, readings in per_path.items():
        cm = {reading: 100.0 * np.array(readings[reading]) for reading in readings_of}
        for reading in readings_of:
            every[reading].extend(readings[reading])
        like, exact, palm = cm["mediapipe-like"], cm["exact"], cm["model palm"]
        print(f"| {name} | {np.median(like):.2f} | {np.percentile(like, 90):.2f} | {like.max():.2f} | "
              f"{np.median(exact):.2f} / {np.percentile(exact, 90):.2f} | "
              f"{np.median(palm):.2f} / {np.percentile(palm, 90):.2f} |")  # fmt: skip
    cm = {reading: 100.0 * np.array(every[reading]) for reading in readings_of}
    like = cm["mediapipe-like"]
    median_cm, p90_cm = float(np.median(like)), float(np.percentile(like, 90))
    print(f"| **all {len(like)}** | **{median_cm:.2f}** | **{p90_cm:.2f}** | {like.max():.2f} | "
          f"{np.median(cm['exact']):.2f} / {np.percentile(cm['exact'], 90):.2f} | "
          f"{np.median(cm['model palm']):.2f} / {np.percentile(cm['model palm'], 90):.2f} |")  # fmt: skip
    print()
    judge.at_most("varied_hand_shape_rmse_median_cm", median_cm, 100 * VARIED_GOALS_M[0], " cm")
    judge.at_most("varied_hand_shape_rmse_p90_cm", p90_cm, 100 * VARIED_GOALS_M[1], " cm")


def bench_fitted_hand(seeds: list[int], shapes: tuple[str, ...], spread: float = 0.15) -> None:
    """Part 6 (a diagnosis, not judged): part 5's recordings (MediaPipe-like world landmarks) read
    against different hands, to show where the varied hands' error comes from.

    The varied hand's true open hand (what no reader has), the model open hand, each frame's pose as
    the hand reader makes it (against the hand known when the frame came), and the shipped path (those
    poses solved again against the hand all the drawing's frames teach, PathRecorder.finish).
    """
    paths = {shape: shape_path(shape, duration_s=6.0, depth_m=0.6, size_m=0.25) for shape in shapes}
    paths.update(real_motions())
    profile = TrajectoryProfile()
    model_hand = in_palm_frame(hand_landmarks_m(OPEN_PALM, 1.0, "Right"), "Right")
    errors: dict[str, list[float]] = {}
    for t_s, points in paths.values():
        for seed in seeds:
            body = varied_body(spread, np.random.default_rng([seed, 2]))  # the build synth --hand-variation draws
            result = synthesize(
                t_s, points, camera=CAMERA, noise_px=1.5, dropout=0.05, seed=seed, body=body,
                world_error=MEDIAPIPE_WORLD_ERROR,
            )  # fmt: skip
            true_hand = in_palm_frame(body_landmarks_m(body, OPEN_PALM, 1.0, "Right"), "Right")
            known = OpenHandEstimator()
            recorders = {name: PathRecorder() for name in ("true open hand", "model open hand", "as read", "shipped")}
            for frame in result.frames:
                if frame.hand is None:
                    continue
                known.update(frame.hand, True)
                read = estimate_hand_pose(frame.hand, CAMERA, frame.t_s, 1.0, known.object_for(frame.hand))
                for name, hand_m in (("true open hand", true_hand), ("model open hand", model_hand)):
                    fixed = estimate_hand_pose(frame.hand, CAMERA, frame.t_s, 1.0, hand_m)
                    if fixed is not None:
                        recorders[name].add(frame.t_s, fixed)
                if read is not None:
                    recorders["as read"].add(frame.t_s, read)
                    recorders["shipped"].add(frame.t_s, read, frame.hand)
            for name, recorder in recorders.items():
                smoothed = smooth(recorder.finish(profile), profile)
                e = truth_errors(
                    np.asarray(smoothed.t_s), np.asarray(smoothed.position_m), result.truth_t_s, result.truth_m
                )
                errors.setdefault(name, []).append(100.0 * e.shape_rmse_m)
    print(
        f"\n### Which hand PnP fits: part 5's recordings (MediaPipe-like world landmarks), {len(seeds)} seeds, shape rmse cm\n"
    )
    print("| fitted against | median | 90th pct | max |")
    print("|---|---|---|---|")
    for name, values in errors.items():
        print(f"| {name} | {np.median(values):.2f} | {np.percentile(values, 90):.2f} | {max(values):.2f} |")


def write_figures(folder: Path) -> None:
    """The pictures in docs/trajectory.md: a noisy spiral through PnP + RTS and the seed's method, and the
    smoothers on a clean star."""
    from controller.report.plots import plot_paths_3d
    from controller.trajectory.pipeline import plot_result, trajectory_from_frames

    t_s, points = shape_path("spiral", duration_s=6.0, depth_m=0.6, size_m=0.25)
    result = synthesize(t_s, points, camera=CAMERA, noise_px=1.5, dropout=0.05, seed=1)
    header = RecordingHeader(camera=CAMERA, extra={"pose_intervals": [list(p) for p in result.pose_intervals]})
    truth = (result.truth_t_s, result.truth_m)
    for method in METHODS:
        smoothing: Smoothing = "ridge" if method == "seed" else "rts"  # the seed's whole pipeline beside ours
        profile = TrajectoryProfile(method=method, smoothing=smoothing)
        run = trajectory_from_frames(header, result.frames, profile, truth=truth, detect_source="header")
        print(f"wrote {plot_result(run, folder / f'trajectory-spiral-{method}.png', truth)}")
    t_s, truth_m = _sampled("star", 0.6, 0.25)
    paths = [("truth", t_s, truth_m)]
    clean_smoothers: tuple[Smoothing, ...] = ("ridge", "rts")
    for smoothing in clean_smoothers:
        fitted = smooth_positions(t_s, truth_m, TrajectoryProfile(smoothing=smoothing))
        paths.append((f"{smoothing} of the clean path", t_s, fitted))
    out = plot_paths_3d(paths, folder / "trajectory-star-smoothers.png", title="clean star: seed ridge vs rts")
    print(f"wrote {out}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="one seed and three shapes")
    parser.add_argument(
        "--only", choices=("poses", "smoothers", "timing", "parameters", "varied", "hands"), default=None
    )
    parser.add_argument("--figures", type=Path, default=None, help="write the doc figures into this folder and stop")
    parser.add_argument(
        "--varied-seeds", type=int, nargs=2, default=(0, 8), metavar=("FIRST", "STOP"),
        help="part 5's seeds: range(FIRST, STOP) (default 0 8; e.g. 8 24 for seeds the defaults never saw)",
    )  # fmt: skip
    add_goal_arguments(parser)
    args = parser.parse_args()
    judge = Judge("trajectory", args.goal, expects_goals=args.only in (None, *JUDGED_PARTS))
    if args.figures is not None:
        write_figures(args.figures)
        return 0
    seeds = [1] if args.quick else [1, 2, 3]
    shapes = ("circle", "spiral", "star") if args.quick else SHAPES
    if args.only in (None, "timing"):
        bench_timing(5 if args.quick else 20, judge)
    if args.only in (None, "smoothers"):
        bench_smoothers(seeds, shapes)
    if args.only in (None, "poses"):
        bench_poses(seeds, shapes, judge)
    if args.only in (None, "parameters"):
        bench_parameters(seeds, shapes)
    if args.only in (None, "varied"):
        bench_varied([0, 1] if args.quick else list(range(*args.varied_seeds)), shapes, judge)
    if args.only in (None, "hands"):
        bench_fitted_hand([0] if args.quick else [0, 1, 2], shapes)
    return judge.verdict()


if __name__ == "__main__":
    raise SystemExit(main())
