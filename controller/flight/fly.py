"""``handpilot fly``: a saved plan flown by the one flight loop, on the simulator or a real drone.

The plan is the source instead of a hand: the daemon (``run_daemon``) flies it with the same
FlightController, safety supervisor, estimator and tracker as ``handpilot run``, so every guard holds
(a battery that dies in flight lands by the battery guard, exit 3). On the simulator the run is on a
simulated clock (faster than real time) and scored against the simulator's truth; on a Tello it runs
on the real clock under the same signals as ``run`` and reports the estimate's figures only.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

from controller.backends.registry import open_backend
from controller.clock import Clock, FakeClock, MonotonicClock
from controller.flight.daemon import RunSummary, StatusLine, TickObserver, run_daemon
from controller.flight.flight_score import FlightScore
from controller.flight.signals import InterruptCounter, stop_signals_heard
from controller.messages import FlightPlan, HandFrame, HandReading
from controller.perception.camera import CameraModel
from controller.planning.planner import verify_plan
from controller.profile import Profile
from controller.report.run_report import TickRecords, write_fly_report

NO_SCORE = FlightScore(
    duration_s=0.0,
    tracking_rmse_m=float("nan"),
    max_error_m=float("nan"),
    final_error_m=float("nan"),
    max_speed_mps=(float("nan"), float("nan"), float("nan")),
    limit_violations=0,
    geofence_breaches=0,
)


class NoHandFeed:
    """The hand source of a saved plan's flight: no frames, and nothing more will come."""

    error: str | None = None

    def start(self) -> None:
        pass

    def latest(self, now_s: float) -> HandReading | None:
        return None

    @property
    def ready(self) -> bool:
        return True

    @property
    def finished(self) -> bool:
        return True

    def stats(self) -> dict[str, float | int]:
        return {"frames": 0}

    def stop(self) -> None:
        pass

    @property
    def camera(self) -> CameraModel | None:
        return None

    def frames_after(self, after_s: float, now_s: float) -> list[HandFrame]:
        return []


def fly_saved_plan(
    plan: FlightPlan,
    profile: Profile,
    backend_uri: str,
    *,
    clock: Clock | None = None,
    controller: str | None = None,
    log_dir: Path | None = None,
    interrupts: InterruptCounter | None = None,
    status: StatusLine | None = None,
    observer: TickObserver | None = None,
) -> RunSummary:
    """Fly ``plan`` through the daemon's loop (verified first: never a plan that leaves the box or the limits)."""
    verify_plan(plan, profile)
    simulated = backend_uri.partition(":")[0].strip().lower() == "sim"
    clock = clock or (FakeClock() if simulated else MonotonicClock())
    backend = open_backend(backend_uri, profile, clock)
    priority = profile.control.realtime_priority if isinstance(clock, MonotonicClock) else 0
    return run_daemon(
        profile,
        NoHandFeed(),
        backend,
        clock,
        log_dir=log_dir,
        interrupts=interrupts,
        status=status,
        saved_plan=plan,
        tracker_kind=controller,
        realtime_priority=priority,
        observer=observer,
    )


def run_fly(
    plan: FlightPlan,
    profile: Profile,
    backend_uri: str,
    controller: str | None = None,
    plot_png: Path | None = None,
    error_png: Path | None = None,
    report_html: Path | None = None,
    log_dir: Path | None = None,
    plan_name: str = "",
) -> tuple[dict[str, Any], int]:
    """``handpilot fly``: the plan flown and scored; returns the JSON-ready figures and the exit code.

    ``report_html``: also write the flight's HTML report there (controller/report/run_report.py).
    """
    counter = InterruptCounter()
    ticks = TickRecords()  # for the report: every tick's flight-log record, kept in memory
    with stop_signals_heard(counter):
        summary = fly_saved_plan(
            plan,
            profile,
            backend_uri,
            controller=controller,
            log_dir=log_dir,
            interrupts=counter,
            status=StatusLine(sys.stderr, enabled=False),
            observer=ticks if report_html is not None else None,
        )
    score = summary.score or NO_SCORE
    figures = score.as_json()
    figures.update(
        {
            "exit_code": summary.exit_code,
            "exit_reason": summary.exit_reason,
            "failsafe_reason": summary.failsafe_reason,
            "landed": summary.landed,
            "took_off": summary.took_off,
            "states_visited": summary.states_visited,
            "ticks": summary.ticks,
            "overruns": summary.overruns,
            "tick_compute_p99_ms": round(summary.tick_compute_p99_ms, 3),
            "realtime_priority": summary.realtime_priority,
            "cpus_awake": summary.cpus_awake,
            "flight_log": summary.flight_log,
            "report": None if report_html is None or not ticks.records else str(report_html),
            "identified": summary.identified,
        }
    )
    flown = summary.flown
    title = controller or profile.control.controller
    if plot_png is not None and flown is not None:
        from controller.report.plots import plot_paths_3d

        plot_paths_3d(
            [("planned", flown.t_s, flown.planned_m), ("flown (truth)", flown.t_s, flown.flown_m)],
            plot_png,
            title=f"{title}: rmse {100 * score.tracking_rmse_m:.1f} cm",
            axis_labels=("right (m)", "forward (m)", "up (m)"),
        )
    if error_png is not None and flown is not None:
        from controller.report.plots import plot_errors_vs_time

        plot_errors_vs_time(
            [
                ("truth - plan", flown.t_s, np.linalg.norm(flown.flown_m - flown.planned_m, axis=1)),
                ("estimate - truth", flown.t_s, np.linalg.norm(flown.estimate_m - flown.flown_m, axis=1)),
            ],
            error_png,
            title=f"{title}: tracking and estimation error",
        )
    if report_html is not None and ticks.records:  # no ticks: nothing was tried, nothing to report
        title = f"handpilot fly: {plan_name or 'a saved plan'} ({title})"
        write_fly_report(ticks.records, profile, report_html, title=title, summary=figures)
    return figures, summary.exit_code
