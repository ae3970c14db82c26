"""Benchmark: how long after its launch ``handpilot fly --json`` hears the stop signals (docs/signals.md).

Before our handlers are in, a SIGTERM or SIGHUP ends the process with nothing printed, where ``fly --json`` promises
its object on every exit. This launches ``handpilot fly PLAN --no-report --json`` (the console script beside this
interpreter) and, interleaved with it, a bare interpreter that puts in the same three handlers on its first line
(``python -c``, the built-in ``_signal`` module): the floor no Python program gets under. Each launch is polled from
here through /proc/PID/status's caught-signal mask until SIGTERM, SIGHUP and SIGQUIT are caught (Python itself
catches only SIGINT), then ended with SIGTERM. Timing: a busy machine moves both; the goal is on the difference of
the medians, what our own start adds to the interpreter's.

Goal (judged; exit 1 when missed, tools/bench/goals.py): the script's median at most 25 ms over the bare
interpreter's.

Run: uv run python tools/bench/signal_window.py [--launches N] [--goal NAME=LIMIT]
"""

from __future__ import annotations

import argparse
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from goals import Judge, add_goal_arguments  # tools/bench/goals.py, beside this script

CAUGHT = (signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT)
BARE = "import _signal\nfor s in (15, 1, 3): _signal.signal(s, lambda *_: None)\nimport time\ntime.sleep(5)\n"


def _handlers_in(pid: int) -> bool:
    """SIGTERM, SIGHUP and SIGQUIT caught (False too once the process is gone)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    caught = int(next(line.split()[1] for line in status.splitlines() if line.startswith("SigCgt:")), 16)
    return all(caught >> (signum - 1) & 1 for signum in CAUGHT)


def _launch_to_handlers_ms(argv: list[str], cwd: Path) -> float:
    """Milliseconds from the launch of ``argv`` until its handlers are in (the process then ended by SIGTERM)."""
    started_s = time.perf_counter()
    process = subprocess.Popen(argv, cwd=cwd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)  # fmt: skip
    while not _handlers_in(process.pid):
        if process.poll() is not None:
            raise SystemExit(f"signal_window: {argv[0]} ended before its handlers were in (exit {process.returncode})")
    took_ms = 1e3 * (time.perf_counter() - started_s)
    process.send_signal(signal.SIGTERM)
    process.wait(timeout=60)
    return took_ms


def _spread(values_ms: list[float]) -> str:
    ordered = sorted(values_ms)

    def quartile(fraction: float) -> float:
        return ordered[round(fraction * (len(ordered) - 1))]

    return (f"median {statistics.median(ordered):.1f} ms (p25-p75 {quartile(0.25):.1f}-{quartile(0.75):.1f}, "
            f"{ordered[0]:.1f}-{ordered[-1]:.1f})")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--launches", type=int, default=40, help="launches of each (default 40)")
    add_goal_arguments(parser)
    args = parser.parse_args()
    if args.launches < 1:
        parser.error(f"--launches: {args.launches} is not a count; give 1 or more")
    judge = Judge("signal_window", args.goal)
    script = Path(sys.executable).with_name("handpilot")
    if not script.exists():
        raise SystemExit(f"signal_window: no handpilot script beside {sys.executable}; run it with `uv run python`")
    from controller.messages import Trajectory, frozen_array
    from controller.planning.plan_io import save_plan
    from controller.planning.planner import make_plan
    from controller.profile import Profile
    from controller.sim.synthetic_hand import shape_path

    with tempfile.TemporaryDirectory() as folder:
        cwd = Path(folder)
        t_s, path_m = shape_path("line", duration_s=20.0, rate_hz=30.0)  # still being flown when it is signalled
        save_plan(cwd / "plan.json", make_plan(Trajectory(frozen_array(t_s), frozen_array(path_m)), Profile()))
        ours, bare = [], []
        for _ in range(args.launches):
            ours.append(_launch_to_handlers_ms([str(script), "fly", str(cwd / "plan.json"), "--no-report", "--json"],
                                               cwd))  # fmt: skip
            bare.append(_launch_to_handlers_ms([sys.executable, "-c", BARE], cwd))
    print(f"launch to the stop-signal handlers in, {args.launches} launches each, interleaved:")
    print(f"  handpilot fly PLAN --no-report --json: {_spread(ours)}")
    print(f"  bare interpreter, three _signal handlers on its first line: {_spread(bare)}")
    judge.at_most("fly_over_bare_median_ms", statistics.median(ours) - statistics.median(bare), 25.0, " ms")
    raise SystemExit(judge.verdict())


if __name__ == "__main__":
    main()
