"""Benchmark: the scripted interaction flown through ROS against ``handpilot ros-sim``, beside the same on ``sim``.

For each shape the synthetic hand draws (``handpilot synth --script full``) and each seed (the hand's
noise and the physics' noise and drift), on a roscore this tool starts on a free port:
- ``handpilot run --backend sim:SEED`` (the simulated clock, as a replay on sim runs by default),
- with ``--real-clock-sim`` also ``--backend sim:SEED --clock real`` (the loop's own share of the timing),
- ``handpilot ros-sim --seed SEED`` and ``handpilot run --backend ros:NS`` (real clock, real messages),
then, once, a ROS flight whose ros-sim is killed (SIGKILL) in the air. Tracking rmse is the distance
between the plan's reference and the simulator's truth over the ticks that fly the plan (as
``handpilot demo`` reports it); the ROS runs get the truth from ``ground_truth/state``.

Goals (tools/bench/goals.py; exit 1 when one is missed): every flight lands and exits 0 without a traceback;
|rmse(ros) - rmse(sim)| <= 0.5 cm per shape and seed (rmse as the run's summary reports it, ``tracking_rmse_m``);
period jitter p99 <= 2 ms on the ROS runs; the killed run exits 3 with a link failsafe and no traceback.
Draws docs/figures/ros-flight.png (the first shape: plan, flown through ROS, flown on sim).

Run: uv run python tools/bench/ros_flight.py [--shapes circle,figure8] [--seeds 1] [--figure PATH]
Needs ROS 1 (docs/ros.md). About 45 s of real time per ROS flight. Its roscore (with rosmaster and rosout),
ros-sims and runs never outlive it, whether it ends, fails, is interrupted (SIGINT, SIGTERM, SIGHUP) or is
killed (controller/ros/master_process.py; tests/ros/test_no_orphans.py).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from goals import Judge, add_goal_arguments  # tools/bench/goals.py, beside this script

from controller.ros.master_process import RosCore, die_with_parent, free_tcp_port

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_FIGURE = ROOT / "docs" / "figures" / "ros-flight.png"
RMSE_GAP_GOAL_M = 0.005
JITTER_P99_GOAL_MS = 2.0
RUN_TIMEOUT_S = 150.0


def handpilot(*argv: str) -> list[str]:
    return [sys.executable, "-m", "controller", *argv]


@contextlib.contextmanager
def roscore(workdir: Path) -> Iterator[str]:
    """A roscore on a free port, stopped on every way out; ROS_MASTER_URI set for this process and its runs."""
    core = RosCore(free_tcp_port())
    os.environ.update({"ROS_MASTER_URI": core.uri, "ROS_HOME": str(workdir / "ros-home"), "ROS_IP": "127.0.0.1"})
    try:
        if not core.wait_online(30.0):
            raise SystemExit(f"roscore -p {core.port} did not start")
        yield core.uri
    finally:
        core.stop()


def tracking(log_dir: Path, rmse_m: float) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """The run's rmse, with the plan time, reference and truth of the logged ticks that fly the plan (to draw)."""
    from controller.report.flightlog import read_flight_log

    rows = [r for r in read_flight_log(log_dir) if r["reference_m"] is not None and r["truth_m"] is not None]
    if not rows:
        return rmse_m, np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3))
    t_s = np.array([r["t_s"] for r in rows]) - rows[0]["t_s"]
    reference, truth = np.array([r["reference_m"] for r in rows]), np.array([r["truth_m"] for r in rows])
    return rmse_m, t_s, reference, truth


def run(argv: list[str], kill_sim: subprocess.Popen[str] | None = None, log_dir: Path | None = None) -> dict[str, Any]:
    """One ``handpilot run``; with ``kill_sim``, SIGKILL that ros-sim once the log shows the drone up in the plan."""
    started = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               preexec_fn=die_with_parent)  # fmt: skip
    killed = False
    if kill_sim is not None and log_dir is not None:
        deadline_s = time.monotonic() + RUN_TIMEOUT_S
        while not killed and started.poll() is None and time.monotonic() < deadline_s:
            log = log_dir / "flight.jsonl"
            for line in log.read_text().splitlines() if log.exists() else []:
                with contextlib.suppress(json.JSONDecodeError):
                    record = json.loads(line)
                    telemetry = record["telemetry"]
                    if record["state"] == "executing" and telemetry and telemetry["height_m"] > 0.5:
                        kill_sim.send_signal(signal.SIGKILL)
                        killed = True
                        break
            time.sleep(0.2)
    out, err = started.communicate(timeout=RUN_TIMEOUT_S)
    lines = [line for line in out.splitlines() if line.strip()]
    summary = json.loads(lines[-1]) if lines else {}
    return {"code": started.returncode, "summary": summary, "traceback": "Traceback" in err, "killed": killed}


def start_ros_sim(namespace: str, seed: int) -> subprocess.Popen[str]:
    sim = subprocess.Popen(handpilot("ros-sim", "--namespace", namespace, "--seed", str(seed)), cwd=ROOT,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                           preexec_fn=die_with_parent)  # fmt: skip
    import rosgraph

    master = rosgraph.Master("/handpilot_bench")
    deadline_s = time.monotonic() + 30.0
    while not any(name == f"/{namespace}/odom" for name, _ in master.getPublishedTopics("/")):
        if sim.poll() is not None or time.monotonic() > deadline_s:
            raise SystemExit(f"ros-sim for {namespace} did not start")
        time.sleep(0.1)
    return sim


def stop(sim: subprocess.Popen[str]) -> None:
    if sim.poll() is None:
        sim.send_signal(signal.SIGINT)
    sim.communicate(timeout=20)


def draw(figure: Path, shape: str, flights: dict[str, tuple[float, np.ndarray, np.ndarray, np.ndarray]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (path_ax, error_ax) = plt.subplots(1, 2, figsize=(12, 5.2))
    _, _, reference, _ = flights["ros"]
    path_ax.plot(reference[:, 0], reference[:, 2], color="0.6", lw=4, label="plan (the ROS run's reference)")
    styles = {"ros": ("tab:blue", "flown through ROS (ros-sim truth)"), "sim": ("tab:orange", "flown on --backend sim")}
    for name, (rmse_m, t_s, ref, truth) in flights.items():
        color, label = styles[name]
        path_ax.plot(truth[:, 0], truth[:, 2], color=color, lw=1.3, label=f"{label}: rmse {100 * rmse_m:.2f} cm")
        error_ax.plot(t_s, 100 * np.linalg.norm(truth - ref, axis=1), color=color, lw=1.2, label=label)
    path_ax.set(xlabel="right (m)", ylabel="up (m)", title=f"{shape}: the plan and the flown paths (drone frame)")
    path_ax.set_aspect("equal")
    path_ax.legend(loc="lower left", fontsize=8)
    error_ax.set(xlabel="time in the plan (s)", ylabel="distance to the plan (cm)", title="tracking error")
    error_ax.legend(fontsize=8)
    error_ax.grid(alpha=0.3)
    fig.tight_layout()
    figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(figure, dpi=110)
    plt.close(fig)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--shapes", default="circle,figure8", help="shapes the hand draws (default circle,figure8)")
    parser.add_argument("--seeds", default="1", help="the hand's and the physics' seeds, e.g. 1,2,3 (default 1)")
    parser.add_argument("--real-clock-sim", action="store_true", help="also fly sim on the real clock")
    parser.add_argument("--figure", type=Path, default=DEFAULT_FIGURE, help=f"default {DEFAULT_FIGURE}")
    parser.add_argument("--no-kill", action="store_true", help="skip the flight whose ros-sim is killed")
    add_goal_arguments(parser)
    args = parser.parse_args()
    judge = Judge("ros_flight", args.goal)
    from controller.backends.ros_runtime import RosUnavailable, require_ros

    try:
        require_ros()
    except RosUnavailable as exc:
        print(f"ros_flight: {exc}", file=sys.stderr)
        return 2
    workdir = Path(tempfile.mkdtemp(prefix="handpilot-ros-bench-"))
    rows: list[dict[str, Any]] = []
    with roscore(workdir) as uri:
        print(f"roscore at {uri}; work in {workdir}", flush=True)
        shapes = [shape.strip() for shape in args.shapes.split(",") if shape.strip()]
        seeds = [int(seed) for seed in args.seeds.split(",") if seed.strip()]
        for number, (shape, seed) in enumerate((shape, seed) for shape in shapes for seed in seeds):
            rec = workdir / f"{shape}-{seed}.jsonl"
            synth = ["synth", "--shape", shape, "--script", "full", "--seed", str(seed), "--out", str(rec)]
            subprocess.run(handpilot(*synth, "--truth", str(workdir / f"{shape}-{seed}-truth.csv")), cwd=ROOT,
                           check=True, capture_output=True)  # fmt: skip
            flights: dict[str, tuple[float, np.ndarray, np.ndarray, np.ndarray]] = {}
            results: dict[str, dict[str, Any]] = {}
            plan: list[tuple[str, str, list[str]]] = [("sim", f"sim:{seed}", [])]  # (name, backend, extra flags)
            plan += [("sim-real", f"sim:{seed}", ["--clock", "real"])] if args.real_clock_sim else []
            for name, backend, extra in [*plan, ("ros", f"ros:bench{number}", [])]:
                log = workdir / f"{shape}-{seed}-{name}"
                sim = start_ros_sim(f"bench{number}", seed) if name == "ros" else None
                argv = handpilot("run", "--source", f"replay:{rec}", "--backend", backend, "--log", str(log),
                                 "--json-summary", "--status", "off", *extra)  # fmt: skip
                results[name] = run(argv)
                if sim is not None:
                    stop(sim)
                summary = results[name]["summary"]
                flights[name] = tracking(log, float(summary.get("tracking_rmse_m") or "nan"))
                rmse_cm = 100 * flights[name][0]
                print(f"{shape:8} seed {seed}  {name:8} exit {results[name]['code']}  rmse {rmse_cm:.2f} cm"
                      f"  jitter p99 {summary.get('period_jitter_p99_ms')} ms  compute p99 "
                      f"{summary.get('tick_compute_p99_ms')} ms", flush=True)  # fmt: skip
                clean = results[name]["code"] == 0 and summary.get("landed") and not results[name]["traceback"]
                judge.at_least(f"clean_landing_{shape}_{seed}_{name}", 1.0 if clean else 0.0, 1.0)
            rmse_m = {name: flight[0] for name, flight in flights.items()}
            gap_m = abs(rmse_m["ros"] - rmse_m["sim"])
            jitter_ms = float(results["ros"]["summary"].get("period_jitter_p99_ms", float("inf")))
            rows.append({"shape": shape, "seed": seed, "rmse_ros_cm": round(100 * rmse_m["ros"], 3),
                         "rmse_sim_cm": round(100 * rmse_m["sim"], 3), "gap_cm": round(100 * gap_m, 3),
                         "ros_jitter_p99_ms": jitter_ms,
                         "ros_compute_p99_ms": results["ros"]["summary"].get("tick_compute_p99_ms")})  # fmt: skip
            judge.at_most(f"rmse_gap_cm_{shape}_{seed}", 100 * gap_m, 100 * RMSE_GAP_GOAL_M, " cm")
            judge.at_most(f"ros_jitter_p99_ms_{shape}_{seed}", jitter_ms, JITTER_P99_GOAL_MS, " ms")
            if number == 0:
                draw(args.figure, shape, {"ros": flights["ros"], "sim": flights["sim"]})
        if not args.no_kill:
            log = workdir / "killed"
            sim = start_ros_sim("bench_killed", seeds[0])
            argv = handpilot("run", "--source", f"replay:{workdir / f'{shapes[0]}-{seeds[0]}.jsonl'}", "--backend",
                             "ros:bench_killed", "--log", str(log), "--json-summary", "--status", "off")  # fmt: skip
            killed = run(argv, kill_sim=sim, log_dir=log)
            sim.communicate(timeout=10)
            summary = killed["summary"]
            print(f"killed ros-sim in flight: exit {killed['code']}, {summary.get('failsafe_reason')!r}, "
                  f"landed {summary.get('landed')}, traceback {killed['traceback']}", flush=True)  # fmt: skip
            failsafe = "telemetry" in str(summary.get("failsafe_reason"))
            ok = killed["killed"] and killed["code"] == 3 and failsafe and not killed["traceback"]
            judge.at_least("killed_ros_sim_exit_3_link_failsafe", 1.0 if ok else 0.0, 1.0)
    print(json.dumps({"flights": rows, "figure": str(args.figure)}))
    return judge.verdict()


if __name__ == "__main__":
    try:
        sys.exit(main())
    except KeyboardInterrupt:  # roscore and every child are stopped by now (RosCore, die_with_parent)
        print("ros_flight: interrupted", file=sys.stderr)
        sys.exit(130)
