"""The slow horizontal drift, from rounded velocity reports: an exact Bayesian filter on a grid.

Per horizontal axis the drone's ground velocity is the modelled response plus a drift ``d``, a
Gauss-Markov velocity (std ``drift_std_mps``, correlation time ``drift_time_constant_s``), and the
position offset ``o`` is its integral. A report ``y`` (whole dm/s) says only that ``model + d + noise``
lay within ``y``'s cell (+- half a step, or the truncated cell: ``quantised.cell_ends``, by the rule the
identifier found): a likelihood of ``d`` alone. So the posterior is the drift's
distribution on a grid times, per grid point, the mean offset given that drift: given ``d`` now, a
report says nothing more of the past, so ``E[o | d, reports]`` is carried forward exactly through the
drift's transition (``advance``) and is untouched by a report (``update``). The offset estimate is the
posterior mean of ``o``; a drift learnt now corrects the offset flown before. The filter starts with
the drone on the floor, before its takeoff, where it has no drift: the drift's spread grows from 0 in
flight (``s sqrt(1 - exp(-2 t / tau))``), not from the stationary ``s`` (measured: a stationary start
left the worst of 300 flights 0.3 cm further off, docs/planning.md).

Why not a simple rule: a drift of a few mm/s shows only where a speed crosses a cell's edge a little
early or late, and a report near an edge says far more than one in a cell's middle; the grid weighs
every report by what it says (measured against the cell rule it replaces, docs/planning.md).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from controller.messages import FloatArray
from controller.planning.quantised import RULES, cell_ends, log_cell_mass

AXES = 2  # right, forward: the height is measured outright
GRID_POINTS = 81
GRID_SPAN_STD = 5.0  # the grid reaches this many prior standard deviations either side of 0
TIME_TOLERANCE_S = 1e-9
Reading = tuple[float, Sequence[float], Sequence[float], Sequence[float], str]  # time, modelled, report, noise, rule


class DriftEstimate:
    """What the estimator reads of a drift posterior, and how it hands it reports (``DriftFilter``, one prior;
    ``drift_mixture.DriftMixture``, a prior over the drift's size). ``published`` is what the estimator adds
    to the model, one tuple replaced whole (so a tick never reads half an update): (time, offset right,
    offset forward, drift right, drift forward); ``offset_m(t_s)`` and ``drift_mps`` read it.
    ``believed_std_mps``: the drift's std the estimate believes now (rounded to 0.01 mm/s: the flight log's
    ``identified.drift_std_mps``). ``fault`` says why reading stopped. A subclass gives ``advance``, ``update``
    and ``restarted``."""

    published: tuple[float, float, float, float, float]
    believed_std_mps: float
    fault: str

    def advance(self, t_s: float) -> None:
        raise NotImplementedError

    def update(
        self,
        modelled_mps: Sequence[float],
        reported_mps: Sequence[float],
        noise_mps: Sequence[float],
        rule: str = RULES[0],
    ) -> float:
        raise NotImplementedError

    def restarted(self, t_s: float) -> DriftEstimate:
        raise NotImplementedError

    @property
    def drift_mps(self) -> tuple[float, float]:
        """The posterior mean drift, per horizontal axis."""
        _, _, _, drift_x, drift_y = self.published
        return drift_x, drift_y

    def offset_m(self, t_s: float) -> tuple[float, float]:
        """The posterior mean offset at ``t_s`` (carried on at the mean drift past the last ``advance``)."""
        at_s, offset_x, offset_y, drift_x, drift_y = self.published
        return offset_x + drift_x * (t_s - at_s), offset_y + drift_y * (t_s - at_s)

    def read(self, reports: Sequence[Reading]) -> None:
        """Each report of the batch in turn: ``(t_s, modelled, reported, noise, rule)``, carried to its time and
        read."""
        for t_s, modelled_mps, reported_mps, noise_mps, rule in reports:
            self.advance(t_s)
            self.update(modelled_mps, reported_mps, noise_mps, rule)

    def read_guarded(self, reports: Sequence[Reading]) -> None:
        """``read`` on a worker: a fault stops the reading and leaves the published estimate where it was."""
        if self.fault:
            return
        before = self.published
        try:
            self.read(reports)
        except Exception as exc:  # nothing on the worker may reach the loop; the estimate stays as it was
            self.published = before  # (a batch half read is not published; nothing is read after a fault)
            self.fault = f"{type(exc).__name__}: {exc}"


class DriftFilter(DriftEstimate):
    """Posterior of the horizontal drift and of its integral, from the reports' cells, under one prior.

    ``advance(t_s)`` carries it to ``t_s`` (the drift's own motion); ``update(modelled, reported,
    noise, rule)`` folds in one report per axis (``modelled``: the velocity the commands should produce,
    ``noise``: the std of report and model error before the rounding, ``rule``: how the report was rounded,
    quantised.RULES) and returns how likely the prior made that report (its log evidence: what
    ``drift_mixture`` weighs priors by); ``read(reports)`` does both for each report of a batch, and runs off
    the tick (the identifier's worker on the real clock: numpy on 81 points is too many calls for it).
    """

    def __init__(self, t_s: float, drift_std_mps: float, drift_time_constant_s: float) -> None:
        self._std_mps = drift_std_mps
        self._time_constant_s = drift_time_constant_s
        middle = GRID_POINTS // 2
        step = GRID_SPAN_STD * max(drift_std_mps, 1e-6) / middle
        self._grid_mps = step * (np.arange(GRID_POINTS, dtype=np.float64) - middle)  # -span .. span
        # It starts where the drone stands on the floor, before its takeoff: no drift yet (it grows in flight).
        self._p = np.zeros((AXES, GRID_POINTS))  # (axes, grid): the drift's distribution
        self._p[:, middle] = 1.0
        self._o = np.zeros((AXES, GRID_POINTS))  # the mean offset given each drift
        self._t_s = t_s
        self._kernel_dt_s = math.nan
        self._kernel = self._o  # (made by the first step: see _transition)
        self.published: tuple[float, float, float, float, float] = (t_s, 0.0, 0.0, 0.0, 0.0)
        self.believed_std_mps = round(drift_std_mps, 5)  # (one prior: its own std, whatever the reports say)
        self.fault = ""

    def restarted(self, t_s: float) -> DriftFilter:
        """A new filter of the same prior from ``t_s``, as at the start (the reports read before forgotten); a new
        object, so a batch still being read on the worker goes to the old filter, not to it."""
        return DriftFilter(t_s, self._std_mps, self._time_constant_s)

    def std_mps(self) -> tuple[float, float]:
        """The posterior std of the drift, per horizontal axis (how much the reports have said)."""
        mean = self._p @ self._grid_mps
        spread = self._p @ (self._grid_mps**2) - mean**2
        return float(math.sqrt(max(spread[0], 0.0))), float(math.sqrt(max(spread[1], 0.0)))

    def advance(self, t_s: float) -> None:
        """The drift's transition to ``t_s`` (any step, exactly): the offset gains the drift's integral."""
        dt_s = t_s - self._t_s
        if dt_s <= TIME_TOLERANCE_S or self._std_mps <= 0.0:
            self._t_s = max(self._t_s, t_s)
            self._publish()
            return
        kernel = self._transition(dt_s)  # (to, from)
        # Per axis: p'(j) = sum_i K(j, i) p(i); o'(j) = sum_i K(j, i) p(i) (o(i) + w (d_j + d_i)) / p'(j), as one
        # product of the kernel with (p, p o, p d) of both axes. w (d_i + d_j) is the drift's mean integral
        # between the two ends (a Gauss-Markov bridge): dt / 2 for a short step, the time constant for a long one.
        p, grid = self._p, self._grid_mps
        moved = (kernel @ np.concatenate([p, p * self._o, p * grid]).T).T  # (3 x axes, to)
        carried_p, carried_po, carried_pd = moved[:AXES], moved[AXES : 2 * AXES], moved[2 * AXES :]
        weight_s = self._time_constant_s * math.tanh(0.5 * dt_s / self._time_constant_s)
        self._o = (carried_po + weight_s * (grid * carried_p + carried_pd)) / np.maximum(carried_p, 1e-300)
        self._p = carried_p / carried_p.sum(axis=1, keepdims=True)
        self._t_s = t_s
        self._publish()

    def update(
        self,
        modelled_mps: Sequence[float],
        reported_mps: Sequence[float],
        noise_mps: Sequence[float],
        rule: str = RULES[0],
    ) -> float:
        """One report per horizontal axis; an axis whose ``noise_mps`` is not finite is left as it is. Returns
        the log of the report's probability before it was read (the normalising mass, over the axes read)."""
        used = [axis for axis in range(AXES) if math.isfinite(noise_mps[axis]) and noise_mps[axis] > 0.0]
        if not used:
            return 0.0
        noise = np.array([noise_mps[axis] for axis in used])[:, None]
        mean = np.array([modelled_mps[axis] for axis in used])[:, None] + self._grid_mps[None, :]
        reported = np.array([reported_mps[axis] for axis in used])[:, None]
        cell_lower, cell_upper = cell_ends(reported, rule)
        upper, lower = (cell_upper - mean) / noise, (cell_lower - mean) / noise
        log_likelihood = log_cell_mass(upper, lower)
        most = log_likelihood.max(axis=1, keepdims=True)
        weights = self._p[used] * np.exp(log_likelihood - most)
        mass = weights.sum(axis=1, keepdims=True)
        self._p[used] = weights / mass
        self._publish()
        return float(np.sum(np.log(mass) + most))

    def _transition(self, dt_s: float) -> FloatArray:
        """P(drift moves from grid point i to j in ``dt_s``), columns summing to 1 (cached by step)."""
        if not abs(dt_s - self._kernel_dt_s) <= 1e-6:  # (the first: nan)
            keep = math.exp(-dt_s / self._time_constant_s)
            shock = max(self._std_mps * math.sqrt(1.0 - keep * keep), 1e-12)
            step = self._grid_mps[1] - self._grid_mps[0]
            # A shock narrower than the grid still moves mass: its Gaussian on the grid, at least the neighbours'
            # share it would have in continuous form (the variance kept within a few per cent).
            width = max(shock, 0.5 * step)
            z = (self._grid_mps[:, None] - keep * self._grid_mps[None, :]) / width
            kernel = np.exp(-0.5 * z * z)
            self._kernel = kernel / kernel.sum(axis=0, keepdims=True)
            self._kernel_dt_s = dt_s
        return self._kernel

    def _publish(self) -> None:
        drift = self._p @ self._grid_mps
        offset = np.einsum("ak,ak->a", self._p, self._o)
        self.published = (self._t_s, float(offset[0]), float(offset[1]), float(drift[0]), float(drift[1]))
