"""The HIL fault suite: the whole daemon flies a scripted recording against the mock Tello under each fault.

For every fault SPEC and seed it starts a mock Tello here, runs
``handpilot run --backend tello:127.0.0.1:PORT --source replay:REC`` in a subprocess (the real
djitellopy, real UDP), and counts: faults injected, flights completed, safe landings, crashes,
drones left flying without commands, and lost data. Flights run one at a time (djitellopy holds UDP
8889/8890). Writes a markdown table (``--out``) and prints JSON.

    uv run python tools/hil_fault_suite.py --seeds 2 --out docs/hil-faults.md
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from controller.cli import main as handpilot
from controller.messages import FlightPhase
from controller.profile import load_profile
from controller.sim.faults import parse_fault_spec
from controller.sim.mock_tello import MockTello

REPO_ROOT = Path(__file__).resolve().parents[1]
FAULT_SPECS = (
    "none",
    "drop=0.1",
    "duplicate=0.3",
    "delay-ms=300",
    "delay-ms=8000",
    "error-rate=0.5",
    "state-stop-after-s=16",
    "garbage=2",
    "battery-pct=32,battery-sag=0.6",
    "battery-pct=8",
    "drop=0.1,duplicate=0.3,delay-ms=300,error-rate=0.3,garbage=1",
)
RUN_TIMEOUT_S = 150.0
AUTO_LAND_S = 15.0


@dataclass
class Flight:
    """One daemon run against one faulty mock."""

    spec: str
    seed: int
    exit_code: int
    summary: dict[str, Any]
    mock: dict[str, Any]
    max_telemetry_age_s: float
    wall_s: float
    crashed: bool = field(default=False)
    path_error_m: tuple[float, float] | None = None  # max and RMS distance flown vs planned, while executing
    stderr_tail: str = ""

    @property
    def completed(self) -> bool:
        return self.exit_code == 0 and self.summary.get("exit_reason") == "flight complete"

    @property
    def took_off(self) -> bool:
        return int(self.mock.get("takeoffs", 0)) > 0

    @property
    def landed_safely(self) -> bool:
        """Took off, and is on the ground at the end by a landing (not motors cut), and the daemon says so."""
        landed = bool(self.summary.get("landed")) and self.mock.get("final_phase") == FlightPhase.LANDED.value
        return self.took_off and landed

    @property
    def left_without_commands(self) -> bool:
        return (
            float(self.mock.get("max_flying_silence_s", 0.0)) >= AUTO_LAND_S
            or int(self.mock.get("auto_landings", 0)) > 0
        )


def make_recording(folder: Path) -> Path:
    rec = folder / "rec.jsonl"
    argv = [
        "synth",
        "--shape",
        "circle",
        "--script",
        "full",
        "--seed",
        "1",
        "--out",
        str(rec),
        "--truth",
        str(folder / "t.csv"),
    ]
    if handpilot(argv) != 0:
        raise SystemExit("handpilot synth failed")
    return rec


def max_telemetry_age_s(log_file: Path) -> float:
    """The oldest telemetry the daemon ticked with (tick time minus receive time), from its flight log."""
    worst = 0.0
    if not log_file.exists():
        return float("nan")
    for line in log_file.read_text().splitlines():
        row = json.loads(line)
        telemetry = row.get("telemetry")
        if telemetry is not None:
            worst = max(worst, float(row["t_s"]) - float(telemetry["t_s"]))
    return worst


def path_error_m(mock: MockTello, log_file: Path) -> tuple[float, float] | None:
    """Max and RMS distance between the mock's true position and the plan's reference at each executing tick."""
    if not log_file.exists() or not mock.path:
        return None
    rows = [json.loads(line) for line in log_file.read_text().splitlines()]
    executing = [r for r in rows if r.get("reference_m") is not None]
    if not executing:
        return None
    t_s = np.array([r["t_s"] for r in executing])
    reference = np.array([r["reference_m"] for r in executing])
    path_t = np.array([s.t_s for s in mock.path]) + mock.clock_offset_s
    path_p = np.array([s.position_m for s in mock.path])
    flown = np.column_stack([np.interp(t_s, path_t, path_p[:, i]) for i in range(3)])
    error = np.linalg.norm(flown - reference, axis=1)
    return float(error.max()), float(np.sqrt(np.mean(error**2)))


def fly(spec: str, seed: int, recording: Path, work: Path) -> Flight:
    sim = load_profile(None).backend.sim
    mock = MockTello(sim, parse_fault_spec(spec), host="127.0.0.1", port=0, seed=seed)
    mock.start()
    log_dir = work / f"log-{len(list(work.iterdir()))}"
    start_s = time.monotonic()
    try:
        argv = [
            sys.executable, "-m", "controller", "run", "--source", f"replay:{recording}",
            "--backend", f"tello:127.0.0.1:{mock.port}", "--log", str(log_dir), "--json-summary", "--status", "off",
        ]  # fmt: skip
        done = subprocess.run(argv, cwd=REPO_ROOT, capture_output=True, text=True, timeout=RUN_TIMEOUT_S, check=False)
        time.sleep(0.5)  # let the last state ticks land in the mock's path
    finally:
        mock.stop()
    lines = [line for line in done.stdout.splitlines() if line.startswith("{")]
    summary = json.loads(lines[-1]) if lines else {}
    crashed = not summary or done.returncode not in (0, 3) or "Traceback" in done.stderr
    log_file = log_dir / "flight.jsonl"
    return Flight(
        spec, seed, done.returncode, summary, mock.summary(), max_telemetry_age_s(log_file),
        time.monotonic() - start_s, crashed, path_error_m(mock, log_file), done.stderr[-400:] if done.returncode else "",
    )  # fmt: skip


def lost_data(flights: list[Flight]) -> dict[str, int]:
    lost = {"commands": 0, "replies": 0, "state packets": 0}
    for f in flights:
        injected = f.mock["faults_injected"]
        lost["commands"] += injected.get("drop_command", 0)
        lost["replies"] += injected.get("drop_reply", 0)
        lost["state packets"] += injected.get("drop_state", 0) + injected.get("garbage", 0)
    return lost


def path_text(flights: list[Flight]) -> str:
    errors = [f.path_error_m for f in flights if f.path_error_m is not None]
    if not errors:
        return "-"
    return f"{max(e[0] for e in errors):.3f} / {max(e[1] for e in errors):.3f}"


def table(flights: list[Flight]) -> str:
    header = (
        "| faults (SPEC) | runs | faults injected | took off | completed | safe landings | "
        "failsafe exits | crashes | left flying without commands | lost cmd / reply / state | max telemetry age s | "
        "path error max / RMS m |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    rows = []
    for spec in dict.fromkeys(f.spec for f in flights):
        group = [f for f in flights if f.spec == spec]
        lost = lost_data(group)
        injected = sum(sum(f.mock["faults_injected"].values()) for f in group)
        rows.append(
            f"| `{spec}` | {len(group)} | {injected} | {sum(f.took_off for f in group)} | {sum(f.completed for f in group)} | "
            f"{sum(f.landed_safely for f in group)} | {sum(f.exit_code == 3 for f in group)} | {sum(f.crashed for f in group)} | "
            f"{sum(f.left_without_commands for f in group)} | {lost['commands']} / {lost['replies']} / {lost['state packets']} | "
            f"{max(f.max_telemetry_age_s for f in group):.2f} | {path_text(group)} |"
        )
    lost = lost_data(flights)
    total = (
        f"| **all** | {len(flights)} | {sum(sum(f.mock['faults_injected'].values()) for f in flights)} | "
        f"{sum(f.took_off for f in flights)} | {sum(f.completed for f in flights)} | {sum(f.landed_safely for f in flights)} | "
        f"{sum(f.exit_code == 3 for f in flights)} | {sum(f.crashed for f in flights)} | "
        f"{sum(f.left_without_commands for f in flights)} | {lost['commands']} / {lost['replies']} / {lost['state packets']} | "
        f"{max(f.max_telemetry_age_s for f in flights):.2f} | {path_text(flights)} |"
    )
    return header + "\n".join([*rows, total]) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=2, help="flights per fault SPEC (seeds 1..N)")
    parser.add_argument("--faults", action="append", default=None, help="a fault SPEC (repeatable; default: the suite)")
    parser.add_argument("--out", type=Path, default=None, help="write the markdown table here")
    args = parser.parse_args()
    specs = args.faults or list(FAULT_SPECS)
    flights: list[Flight] = []
    with tempfile.TemporaryDirectory(prefix="hil-faults-") as tmp:
        work = Path(tmp)
        recording = make_recording(work)
        for spec in specs:
            for seed in range(1, args.seeds + 1):
                flight = fly(spec, seed, recording, work)
                flights.append(flight)
                print(
                    f"{spec:<60} seed {seed}: exit {flight.exit_code} {flight.summary.get('exit_reason', '?')!r} "
                    f"landed={flight.landed_safely} injected={flight.mock['faults_injected']} {flight.wall_s:.0f} s",
                    file=sys.stderr,
                    flush=True,
                )
                if flight.stderr_tail:
                    print(f"  stderr: {flight.stderr_tail}", file=sys.stderr, flush=True)
    text = table(flights)
    if args.out is not None:
        args.out.write_text(text)
    print(text)
    print(
        json.dumps(
            [
                {
                    "spec": f.spec,
                    "seed": f.seed,
                    "exit_code": f.exit_code,
                    "summary": f.summary,
                    "mock": f.mock,
                    "path_error_m": f.path_error_m,
                }
                for f in flights
            ]
        )
    )
    return 0 if not any(f.crashed or f.left_without_commands for f in flights) else 1


if __name__ == "__main__":
    raise SystemExit(main())
