"""The HIL fault suite: the whole daemon flies a scripted recording against the mock Tello under each fault.

As root (CI is) every flight gets its own laptop and drone network namespaces (controller/sim/netns.py):
``handpilot mock-tello --host 0.0.0.0 --port 8889 --faults SPEC`` runs in the drone's at 192.168.10.1,
``handpilot run --backend tello --source replay:REC`` in the laptop's, djitellopy with its defaults, as
on a real Tello's Wi-Fi. Two cases are the link's, not the mock's: ``link-down-s=S`` takes the laptop's
interface down for S s once the plan is being flown (``ip link set DEV down``, then ``up``), and
``no-route`` gives the laptop no interface towards the drone at all. Without namespaces (``--netns off``,
or not root) the mock runs on 127.0.0.1 and the link cases are skipped.

Counted per flight: faults injected, flights completed, safe landings, crashes (no summary, a traceback,
"internal error", an exit code other than 0/1/3), drones left flying without commands, who landed it
(``landed_by``) and whether that agrees with the mock's own count (our land: landings >= 1 and no
auto-land; the drone's: an auto-land), and whether the run ended as a user should see it under that fault
(``EXPECTED``: a busy Wi-Fi link, late, jittered or stalling, still completes the flight; a frozen or
reversed drone is still caught under it). Flights run one at a time (djitellopy holds UDP 8889/8890).
Writes a markdown table (``--out``), prints JSON, exits 1 on a crash, a drone left flying, a landing
attributed wrongly or an ending other than the expected one.

    uv run python tools/hil_fault_suite.py --seeds 1 --out /tmp/hil-faults-table.md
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
from controller.port_lock import PortsBusy, tello_ports
from controller.profile import load_profile
from controller.sim.faults import parse_fault_spec
from controller.sim.mock_tello import MockTello
from controller.sim.netns import DroneLink, netns_unavailable

REPO_ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True, slots=True)
class Expected:
    """How a run under a SPEC should end, as the user sees it: the exit code, and words (any one of
    ``reasons``) of the summary's ``exit_reason`` or ``failsafe_reason``."""

    exit_code: int
    reasons: tuple[str, ...]

    def met_by(self, exit_code: int, summary: dict[str, Any]) -> bool:
        said = f"{summary.get('exit_reason') or ''} | {summary.get('failsafe_reason') or ''}"
        return exit_code == self.exit_code and any(reason in said for reason in self.reasons)

    def __str__(self) -> str:
        return f"exit {self.exit_code}, " + " or ".join(repr(reason) for reason in self.reasons)


COMPLETES = Expected(0, ("flight complete",))
CAUGHT_FROZEN = Expected(3, ("not following",))  # the following guard (controller/flight/following.py)
CAUGHT_REVERSED = Expected(3, ("velocity_signs", "not following"))  # the wrong-sign check, or the following guard
# A busy Wi-Fi link (controller/sim/link.py): 100 ms late each way, up to 200 ms more at random (bunched), and a
# 400 ms stall (both ways, released at once) every 4 s on average: over telemetry_timeout_s at times, never
# near telemetry_land_after_s.
BUSY_WIFI = "link-delay-ms=100,jitter-ms=200,stall-every-s=4,stall-ms=400"
# One flight each takes about 45 s: 19 cases keep the suite near 15 minutes (--faults adds any other SPEC).
EXPECTED: dict[str, Expected] = {
    "none": COMPLETES,
    "no-route": Expected(1, ("connect failed",)),
    "link-down-s=8": Expected(3, ("telemetry lost",)),
    "frozen-after-s=17": CAUGHT_FROZEN,
    "reversed-vgx=1": CAUGHT_REVERSED,
    "garbage-reply=0.5": COMPLETES,
    "duplicate=0.3": COMPLETES,
    "delay-ms=8000": COMPLETES,
    "error-rate=0.5": COMPLETES,
    "state-stop-after-s=16": Expected(1, ("telemetry lost",)),
    "state-sdk=1.3,garbage=2": COMPLETES,
    "battery-pct=8": Expected(1, ("takeoff refused: battery low",)),
    "drop=0.1,duplicate=0.3,delay-ms=300,error-rate=0.3,garbage=1,garbage-reply=0.1": COMPLETES,
    "link-delay-ms=150": COMPLETES,
    "jitter-ms=300": COMPLETES,
    "stall-every-s=3,stall-ms=600": COMPLETES,
    BUSY_WIFI: COMPLETES,
    f"frozen-after-s=17,{BUSY_WIFI}": CAUGHT_FROZEN,
    f"reversed-vgx=1,{BUSY_WIFI}": CAUGHT_REVERSED,
}
FAULT_SPECS = tuple(EXPECTED)
LINK_CASES = ("no-route", "link-down-s=")
RUN_TIMEOUT_S = 150.0
PORTS_WAIT_S = 600.0  # a loopback flight waits this long for another Tello client (a HIL test) to end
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
    netns: bool = False
    caught_after_s: float | None = None  # a frozen drone: from the freeze to the daemon's first not-following tick

    @property
    def landed_by(self) -> str | None:
        value = self.summary.get("landed_by")
        return None if value is None else str(value)

    @property
    def attributed_right(self) -> bool:
        """``landed_by`` agrees with the mock's own count of who brought it down (True when nothing flew)."""
        if not self.took_off:
            return self.landed_by is None
        landings, auto = int(self.mock.get("landings", 0)), int(self.mock.get("auto_landings", 0))
        if self.landed_by == "unknown":
            # Honest only where no state could say who brought it down: the stream stopped for good.
            down = self.mock.get("final_phase") == FlightPhase.LANDED.value
            return "state-stop-after-s" in self.spec and landings + auto >= 1 and down
        return {
            "command": landings >= 1 and auto == 0,
            "drone_auto_land": auto >= 1,
            "emergency": int(self.mock.get("emergencies", 0)) >= 1,
        }.get(self.landed_by or "", False)

    @property
    def expected(self) -> Expected | None:
        return EXPECTED.get(self.spec)

    @property
    def as_expected(self) -> bool:
        """It ended as a user should see it under this fault (True for a SPEC with no expectation)."""
        return self.expected is None or self.expected.met_by(self.exit_code, self.summary)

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
    def left_flying(self) -> bool:
        """Still in the air when the mock was switched off."""
        return self.took_off and self.mock.get("final_phase") != FlightPhase.LANDED.value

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


def path_error_m(path: list[tuple[float, Any]], log_file: Path) -> tuple[float, float] | None:
    """Max and RMS distance between the mock's true position and the plan's reference at each executing tick."""
    if not log_file.exists() or not path:
        return None
    rows = [json.loads(line) for line in log_file.read_text().splitlines()]
    executing = [r for r in rows if r.get("reference_m") is not None]
    if not executing:
        return None
    t_s = np.array([r["t_s"] for r in executing])
    reference = np.array([r["reference_m"] for r in executing])
    path_t = np.array([t for t, _ in path])
    path_p = np.array([p for _, p in path])
    flown = np.column_stack([np.interp(t_s, path_t, path_p[:, i]) for i in range(3)])
    error = np.linalg.norm(flown - reference, axis=1)
    return float(error.max()), float(np.sqrt(np.mean(error**2)))


def fly(spec: str, seed: int, recording: Path, work: Path, netns: bool) -> Flight:
    """One daemon flight against one faulty mock, in namespaces or on loopback."""
    log_dir = work / f"log-{len(list(work.iterdir()))}"
    if netns:
        return _fly_in_namespaces(spec, seed, recording, log_dir)
    sim = load_profile(None).backend.sim
    mock = MockTello(sim, parse_fault_spec(spec), host="127.0.0.1", port=0, seed=seed)
    # On loopback the daemon's djitellopy binds this machine's UDP 8889/8890: wait for any other client first.
    with tello_ports(PORTS_WAIT_S, f"hil_fault_suite flight {spec!r}"):
        mock.start()
        start_s = time.monotonic()
        try:
            done = subprocess.run(_run_argv(recording, log_dir, f"tello:127.0.0.1:{mock.port}"), cwd=REPO_ROOT,
                                  capture_output=True, text=True, timeout=RUN_TIMEOUT_S, check=False)  # fmt: skip
            time.sleep(0.5)  # let the last state ticks land in the mock's path
        finally:
            mock.stop()
    path = [(s.t_s + mock.clock_offset_s, s.position_m) for s in mock.path]
    return _flight(spec, seed, done.returncode, done.stdout, done.stderr, mock.summary(), path, log_dir, start_s, False,
                   mock.clock_offset_s)  # fmt: skip


def _run_argv(recording: Path, log_dir: Path, backend: str) -> list[str]:
    return [sys.executable, "-m", "controller", "run", "--source", f"replay:{recording}", "--backend", backend,
            "--log", str(log_dir), "--json-summary", "--status", "off"]  # fmt: skip


def _fly_in_namespaces(spec: str, seed: int, recording: Path, log_dir: Path) -> Flight:
    """The mock at 192.168.10.1:8889 in the drone's namespace, the daemon with ``--backend tello`` in the laptop's."""
    link_down_s = float(spec.split("=", 1)[1]) if spec.startswith("link-down-s=") else None
    mock_spec = "none" if spec == "no-route" or link_down_s is not None else spec
    trace = log_dir.with_name(log_dir.name + "-trace.csv")
    start_s = time.monotonic()
    with DroneLink(route=spec != "no-route") as link:
        mock = subprocess.Popen(
            link.in_drone([sys.executable, "-m", "controller", "mock-tello", "--host", "0.0.0.0", "--port", "8889",
                           "--faults", mock_spec, "--seed", str(seed), "--trace", str(trace)]),
            cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        try:
            assert mock.stdout is not None
            mock.stdout.readline()  # bound and serving
            daemon = subprocess.Popen(link.in_laptop(_run_argv(recording, log_dir, "tello")), cwd=REPO_ROOT,
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
            if link_down_s is not None:
                _cut_link_once_executing(link, log_dir / "flight.jsonl", link_down_s, daemon)
            try:
                out, err = daemon.communicate(timeout=RUN_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                daemon.kill()
                out, err = daemon.communicate()
            time.sleep(0.5)
        finally:
            mock.terminate()
            mock_out, _ = mock.communicate(timeout=20)
    lines = [line for line in mock_out.splitlines() if line.startswith("{")]
    report = json.loads(lines[-1]) if lines else {}
    path, clock_offset_s = _trace(trace)
    return _flight(spec, seed, daemon.returncode, out, err, report, path, log_dir, start_s, True, clock_offset_s)


def _cut_link_once_executing(link: DroneLink, log_file: Path, down_s: float, daemon: subprocess.Popen[str]) -> None:
    """Wait for the plan to be flown, then take the laptop's interface down for ``down_s`` and up again."""
    deadline_s = time.monotonic() + RUN_TIMEOUT_S
    while time.monotonic() < deadline_s and daemon.poll() is None:
        if log_file.exists() and any(_executing(line) for line in log_file.read_text().splitlines()):
            time.sleep(1.0)
            link.link_down()
            time.sleep(down_s)
            link.link_up()
            return
        time.sleep(0.2)


def _executing(line: str) -> bool:
    """A flight-log line of a tick that flew the plan (a line still being written is not one)."""
    try:
        return json.loads(line).get("reference_m") is not None
    except json.JSONDecodeError:
        return False


def _trace(csv_file: Path) -> tuple[list[tuple[float, Any]], float | None]:
    """The mock's flown path from its --trace CSV: (monotonic clock time, position), and the offset from its own
    time to that clock (None without a row)."""
    if not csv_file.exists():
        return [], None
    rows = csv_file.read_text().splitlines()[1:]
    out, offset_s = [], None
    for row in rows:
        cells = row.split(",")
        out.append((float(cells[1]), (float(cells[3]), float(cells[4]), float(cells[5]))))
        offset_s = float(cells[1]) - float(cells[0]) if offset_s is None else offset_s
    return out, offset_s


def _flight(spec: str, seed: int, code: int, stdout: str, stderr: str, report: dict[str, Any],
            path: list[tuple[float, Any]], log_dir: Path, start_s: float, netns: bool,
            clock_offset_s: float | None) -> Flight:  # fmt: skip
    lines = [line for line in stdout.splitlines() if line.startswith("{")]
    summary = json.loads(lines[-1]) if lines else {}
    crashed = not summary or code not in (0, 1, 3) or "Traceback" in stderr or "internal error" in stderr
    log_file = log_dir / "flight.jsonl"
    return Flight(
        spec, seed, code, summary, report, max_telemetry_age_s(log_file), time.monotonic() - start_s, crashed,
        path_error_m(path, log_file), stderr[-400:] if code not in (0, 3) else "", netns,
        caught_after_s(report, clock_offset_s, log_file),
    )  # fmt: skip


def caught_after_s(report: dict[str, Any], clock_offset_s: float | None, log_file: Path) -> float | None:
    """How long after the mock froze (``frozen-after-s``: rc ignored from then on) the daemon's following guard
    first held (its first tick with a "not following" reason), on the monotonic time line both share; None
    when the mock never froze or the guard never held."""
    frozen_s = next((float(e.split()[0]) for e in report.get("events", []) if "frozen" in e), None)
    if frozen_s is None or clock_offset_s is None or not log_file.exists():
        return None
    for line in log_file.read_text().splitlines():
        row = json.loads(line)
        if any("not following" in reason for reason in row.get("safety", {}).get("reasons", [])):
            return float(row["t_s"]) - (frozen_s + clock_offset_s)
    return None


def caught_text(flights: list[Flight]) -> str:
    caught = [f.caught_after_s for f in flights if f.caught_after_s is not None]
    return "-" if not caught else " / ".join(f"{c:.2f}" for c in caught)


def lost_data(flights: list[Flight]) -> dict[str, int]:
    lost = {"commands": 0, "replies": 0, "state packets": 0}
    for f in flights:
        injected = f.mock.get("faults_injected", {})
        lost["commands"] += injected.get("drop_command", 0)
        lost["replies"] += injected.get("drop_reply", 0)
        lost["state packets"] += injected.get("drop_state", 0) + injected.get("garbage", 0)
    return lost


def path_text(flights: list[Flight]) -> str:
    errors = [f.path_error_m for f in flights if f.path_error_m is not None]
    if not errors:
        return "-"
    return f"{max(e[0] for e in errors):.3f} / {max(e[1] for e in errors):.3f}"


def landed_by_text(flights: list[Flight]) -> str:
    counts: dict[str, int] = {}
    for f in flights:
        key = f.landed_by or "never flew"
        counts[key] = counts.get(key, 0) + 1
    return ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))


def table(flights: list[Flight]) -> str:
    header = (
        "| faults (SPEC) | runs | faults injected | took off | completed | safe landings | "
        "failsafe exits | crashes | left flying | left flying without commands | landed by (daemon) | "
        "attributed right | expected ending | as expected | lost cmd / reply / state | max telemetry age s | "
        "path error max / RMS m | frozen: caught after s |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    rows = []
    for spec in dict.fromkeys(f.spec for f in flights):
        group = [f for f in flights if f.spec == spec]
        lost = lost_data(group)
        injected = sum(sum(f.mock.get("faults_injected", {}).values()) for f in group)
        rows.append(
            f"| `{spec}` | {len(group)} | {injected} | {sum(f.took_off for f in group)} | {sum(f.completed for f in group)} | "
            f"{sum(f.landed_safely for f in group)} | {sum(f.exit_code == 3 for f in group)} | {sum(f.crashed for f in group)} | "
            f"{sum(f.left_flying for f in group)} | {sum(f.left_without_commands for f in group)} | {landed_by_text(group)} | "
            f"{sum(f.attributed_right for f in group)}/{len(group)} | {group[0].expected or '-'} | "
            f"{sum(f.as_expected for f in group)}/{len(group)} | "
            f"{lost['commands']} / {lost['replies']} / {lost['state packets']} | "
            f"{max(f.max_telemetry_age_s for f in group):.2f} | {path_text(group)} | {caught_text(group)} |"
        )
    lost = lost_data(flights)
    total = (
        f"| **all** | {len(flights)} | {sum(sum(f.mock['faults_injected'].values()) for f in flights)} | "
        f"{sum(f.took_off for f in flights)} | {sum(f.completed for f in flights)} | {sum(f.landed_safely for f in flights)} | "
        f"{sum(f.exit_code == 3 for f in flights)} | {sum(f.crashed for f in flights)} | "
        f"{sum(f.left_flying for f in flights)} | {sum(f.left_without_commands for f in flights)} | "
        f"{landed_by_text(flights)} | {sum(f.attributed_right for f in flights)}/{len(flights)} | | "
        f"{sum(f.as_expected for f in flights)}/{len(flights)} | "
        f"{lost['commands']} / {lost['replies']} / {lost['state packets']} | "
        f"{max(f.max_telemetry_age_s for f in flights):.2f} | {path_text(flights)} | {caught_text(flights)} |"
    )
    return header + "\n".join([*rows, total]) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=2, help="flights per fault SPEC (seeds 1..N)")
    parser.add_argument("--faults", action="append", default=None, help="a fault SPEC (repeatable; default: the suite)")
    parser.add_argument("--out", type=Path, default=None, help="write the markdown table here")
    parser.add_argument("--netns", choices=("auto", "on", "off"), default="auto",
                        help="laptop and drone network namespaces (auto: when root and `ip netns` work)")  # fmt: skip
    args = parser.parse_args()
    why = netns_unavailable() if args.netns != "off" else "--netns off"
    if why and args.netns == "on":
        raise SystemExit(f"hil_fault_suite: cannot make network namespaces: {why}")
    netns = why is None
    if not netns:
        print(f"hil_fault_suite: on loopback ({why}); the link cases are skipped", file=sys.stderr)
    specs = [s for s in (args.faults or list(FAULT_SPECS)) if netns or not s.startswith(LINK_CASES)]
    flights: list[Flight] = []
    with tempfile.TemporaryDirectory(prefix="hil-faults-") as tmp:
        work = Path(tmp)
        recording = make_recording(work)
        for spec in specs:
            for seed in range(1, args.seeds + 1):
                try:
                    flight = fly(spec, seed, recording, work, netns)
                except PortsBusy as exc:
                    raise SystemExit(f"hil_fault_suite: {exc}") from None
                flights.append(flight)
                print(
                    f"{spec:<60} seed {seed}: exit {flight.exit_code} {flight.summary.get('exit_reason', '?')!r} "
                    f"landed={flight.landed_safely} by={flight.landed_by} right={flight.attributed_right} "
                    f"expected={flight.as_expected} caught_after_s={flight.caught_after_s} "
                    f"injected={flight.mock.get('faults_injected')} {flight.wall_s:.0f} s",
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
                    "expected": None if f.expected is None else str(f.expected),
                    "as_expected": f.as_expected,
                    "caught_after_s": f.caught_after_s,
                }
                for f in flights
            ]
        )
    )
    bad = [
        f
        for f in flights
        if f.crashed or f.left_without_commands or f.left_flying or not f.attributed_right or not f.as_expected
    ]
    return 0 if not bad else 1


if __name__ == "__main__":
    raise SystemExit(main())
