"""The drift's size learnt in flight: Bayesian model averaging over drift filters of different priors.

No one has measured a real Tello's drift, and one prior (``control.drift_std_mps``) costs where the drift is
smaller (it reads the reports' noise as a drift of its own size) and under-reads a larger one
(docs/planning.md, the mismatch table). So the drift's size (and its correlation time) is itself unknown,
with a prior over a bounded set of hypotheses: each hypothesis is an exact grid filter
(``drift_filter.DriftFilter``), each report's normalising mass under it is how likely that hypothesis made
the report, and the product of those masses (its evidence) times its prior weight is its posterior
weight. The published estimate is the weighted mixture of the filters' estimates: the exact posterior mean
under the hierarchical prior (the weights and each filter's posterior are exact given the reports, and a
hypothesis' filter is the posterior given that hypothesis). One hypothesis is the one filter, exactly.

It is the profile's choice (``control.drift_std_sizes_mps``; default: none, the one filter): measured, it no
longer costs where the drift is 1 mm/s, and it costs where the drift's law is the one filter's prior (the
default simulator's: there the one filter is already the exact posterior; docs/planning.md).
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Sequence

import numpy as np

from controller.planning.drift_filter import DriftEstimate, DriftFilter
from controller.planning.quantised import RULES

Hypothesis = tuple[float, float]  # drift std (m/s), correlation time (s)


@functools.lru_cache(maxsize=8)  # (a flight's mixture is made on the tick: the same prior each time)
def size_prior(std_mean_mps: float, sizes_mps: tuple[float, ...]) -> tuple[float, ...]:
    """Each size's prior probability under an exponential prior on the drift's std of mean ``std_mean_mps``
    (the penalised-complexity prior of a Gaussian std: it shrinks towards no drift, and a larger drift needs
    the reports' evidence), each size standing for the stds nearest it in log (from 0 below the first, to
    infinity above the last)."""
    ordered = sorted(sizes_mps)
    edges = [0.0, *(math.sqrt(low * high) for low, high in itertools.pairwise(ordered)), math.inf]
    mass = {size: math.exp(-lo / std_mean_mps) - math.exp(-hi / std_mean_mps)
            for size, (lo, hi) in zip(ordered, itertools.pairwise(edges), strict=True)}  # fmt: skip
    return tuple(mass[size] for size in sizes_mps)


def flight_drift(
    t_s: float, std_mps: float, time_constant_s: float, sizes_mps: tuple[float, ...], time_factors: tuple[float, ...]
) -> DriftMixture:
    """The drift estimate a flight starts with (the profile's ``control.drift_*``): a Gauss-Markov drift of a std
    among ``sizes_mps`` (prior: ``size_prior`` of mean ``std_mps``; none: ``std_mps`` alone) and a correlation time
    among ``time_constant_s`` x ``time_factors`` (equally likely: a prior uniform in log over the set), every pair a
    hypothesis; a std of 0 estimates no drift (one filter of std 0: it reads nothing), one std and the factor 1 is
    the one filter of that prior."""
    if std_mps <= 0.0:
        return DriftMixture(t_s, [(0.0, time_constant_s)])
    sizes = sizes_mps or (std_mps,)
    sizes_prior = size_prior(std_mps, sizes)
    hypotheses = [(size, factor * time_constant_s) for size in sizes for factor in time_factors]
    return DriftMixture(t_s, hypotheses, [weight for weight in sizes_prior for _ in time_factors])


class DriftMixture(DriftEstimate):
    """The drift posterior under a prior over its (std, correlation time): one ``DriftFilter`` per hypothesis,
    weighed by its evidence.

    ``hypotheses``: the (std, time constant) pairs, ``prior_weights`` their prior probabilities (default:
    equal). ``published`` is the mixture's (one tuple replaced whole, as the one filter's); ``weights`` the
    hypotheses' posterior probabilities and ``believed_std_mps`` the posterior mean drift std, each replaced
    whole after every report.
    """

    def __init__(
        self, t_s: float, hypotheses: Sequence[Hypothesis], prior_weights: Sequence[float] | None = None
    ) -> None:
        prior = [1.0] * len(hypotheses) if prior_weights is None else [float(w) for w in prior_weights]
        if not hypotheses or len(prior) != len(hypotheses) or not min(prior) > 0.0 or not max(prior) < math.inf:
            raise ValueError(
                f"a drift mixture needs one or more (std, time constant) hypotheses ({list(hypotheses)}) and one "
                f"positive prior weight for each ({prior})"
            )
        total = sum(prior)
        self.hypotheses = tuple(hypotheses)
        self._prior = tuple(w / total for w in prior)
        self._start_s = t_s
        self._filters: list[DriftFilter] = []  # made by the first report read (off the tick: see _read_by)
        self._log_weights = np.zeros(0)
        self.fault = ""
        self.weights: tuple[float, ...] = self._prior
        self.believed_std_mps = self._believed(self._prior)
        self.published: tuple[float, float, float, float, float] = (t_s, 0.0, 0.0, 0.0, 0.0)

    def restarted(self, t_s: float) -> DriftMixture:
        """A new mixture of the same prior from ``t_s`` (the reports read before forgotten, the weights too)."""
        return DriftMixture(t_s, self.hypotheses, self._prior)

    def _read_by(self) -> list[DriftFilter]:
        """The hypotheses' filters, made at the first need: a mixture is made on the tick (at the first telemetry,
        at a takeoff, at a new rounding rule), its filters' numpy belongs off it, with the reading."""
        if not self._filters:
            self._filters = [DriftFilter(self._start_s, std, tau) for std, tau in self.hypotheses]
            self._log_weights = np.log(np.array(self._prior))
        return self._filters

    def advance(self, t_s: float) -> None:
        """Every hypothesis' drift carried to ``t_s`` (the weights do not move: no report)."""
        for drift in self._read_by():
            drift.advance(t_s)
        self._publish()

    def update(
        self,
        modelled_mps: Sequence[float],
        reported_mps: Sequence[float],
        noise_mps: Sequence[float],
        rule: str = RULES[0],
    ) -> float:
        """One report per horizontal axis read by every hypothesis, each weight times its evidence; returns the
        mixture's own log evidence of the report."""
        evidence = np.array([drift.update(modelled_mps, reported_mps, noise_mps, rule) for drift in self._read_by()])
        log_weights = self._log_weights + evidence
        most = float(log_weights.max())
        total = most + math.log(float(np.exp(log_weights - most).sum()))
        self._log_weights = log_weights - total  # normalised: the log posterior probabilities
        weights = np.exp(self._log_weights)
        self.weights = tuple(float(w) for w in weights)
        self.believed_std_mps = self._believed(self.weights)
        self._publish()
        return total

    def std_mps(self) -> tuple[float, float]:
        """The posterior std of the drift per horizontal axis, over the mixture (its spread within each
        hypothesis and between their means)."""
        means = np.array([drift.drift_mps for drift in self._read_by()])  # (hypotheses, axes)
        spreads = np.array([drift.std_mps() for drift in self._read_by()])
        weights = np.asarray(self.weights)
        mean = weights @ means
        second = weights @ (spreads**2 + means**2)
        return float(math.sqrt(max(second[0] - mean[0] ** 2, 0.0))), float(
            math.sqrt(max(second[1] - mean[1] ** 2, 0.0))
        )

    def _believed(self, weights: Sequence[float]) -> float:
        """The posterior mean of the drift's std (rounded as ``DriftEstimate.believed_std_mps`` says)."""
        mean_mps = 0.0
        for weight, (std_mps, _) in zip(weights, self.hypotheses, strict=True):  # (a loop: no calls on the tick)
            mean_mps += weight * std_mps
        return round(mean_mps, 5)

    def _publish(self) -> None:
        offset_x = offset_y = drift_x = drift_y = 0.0  # (0 + 1 x value: one hypothesis publishes its filter's exactly)
        for weight, drift in zip(self.weights, self._filters, strict=True):
            _, ox, oy, dx, dy = drift.published
            offset_x, offset_y = offset_x + weight * ox, offset_y + weight * oy
            drift_x, drift_y = drift_x + weight * dx, drift_y + weight * dy
        self.published = (self._filters[0].published[0], offset_x, offset_y, drift_x, drift_y)
