"""Which rule the drone rounds its speed reports by, read off its height: no model of the drone needed.

The height is reported outright (whole cm), so over a stretch of flight the height's change is the
vertical speed's integral, whatever the drone's gain, lag or delay. The vertical speed reports integrated
by each rule (quantised.RULES: a report's cell middle) miss that change by a residual; the rule that misses
by less is the likelier, and by how much says how strongly. The takeoff (the drone's own 0.8 m climb, before a
single command is sent) decides it: a climb swept through the cells of 0 to 0.4 m/s and back, truncated
reports integrate about 12 cm short of the height's change (simulator, seeds 1-3: residuals 1-5 cm under
the rule flown, 11-18 cm under the other). Later stretches (the hop's vertical legs, a plan's climbs) add to it.
"""

from __future__ import annotations

import math

from controller.planning.quantised import RULES, report_cells

STRETCH_S = 3.0  # a stretch ends after this long (or where the flight phase changes: the takeoff is one)
RESIDUAL_STD_M = 0.03  # a stretch's residual under the rule the drone uses: the heights' noise and whole cm,
# and the reports' own rounding, not averaged out where a speed dwells in one cell (up to 5 cm seen)
STRETCH_LOG_FACTOR_CAP = 10.0  # no one stretch says more than this (a floor that steps under a ToF sensor)


class HeightEvidence:
    """The log Bayes factor of truncation toward zero over rounding to the nearest, from heights and vertical
    speed reports (``read`` each airborne report in time order; ``log_factor`` sums the stretches ended)."""

    def __init__(self) -> None:
        self.log_factor = 0.0
        self._start: tuple[float, float, object] | None = None  # the stretch's first report: time, height, phase
        self._last: tuple[float, float, float] | None = None  # the last report: time, each rule's middle
        self._integrals_m = [0.0, 0.0]  # each rule's integral of the vertical speed since the stretch began

    def read(self, t_s: float, height_m: float, up_mps: float, phase: object) -> None:
        """One report: its time, height and vertical speed, and the flight phase it was sent in."""
        middles = [report_cells((0.0, 0.0, up_mps), rule)[0][2] for rule in RULES]
        if self._start is not None and self._last is not None:
            last_s, last_nearest, last_truncated = self._last
            dt_s = t_s - last_s
            self._integrals_m[0] += 0.5 * (middles[0] + last_nearest) * dt_s  # trapezoids: the speed is smooth
            self._integrals_m[1] += 0.5 * (middles[1] + last_truncated) * dt_s
            start_s, start_height_m, start_phase = self._start
            if phase != start_phase or t_s - start_s >= STRETCH_S:
                rise_m = height_m - start_height_m
                nearest_m, truncated_m = (rise_m - integral for integral in self._integrals_m)
                factor = (nearest_m * nearest_m - truncated_m * truncated_m) / (2.0 * RESIDUAL_STD_M**2)
                self.log_factor += math.copysign(min(abs(factor), STRETCH_LOG_FACTOR_CAP), factor)
                self._start = None
        if self._start is None:
            self._start, self._integrals_m = (t_s, height_m, phase), [0.0, 0.0]
        self._last = (t_s, middles[0], middles[1])
