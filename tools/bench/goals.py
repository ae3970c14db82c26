"""Benchmarks that judge: each figure beside its goal, a verdict, and exit 1 when a goal is missed.

Every script in tools/bench makes one ``Judge``, passes each figure it measures to ``at_most`` or
``at_least`` (which prints the figure, the goal and ok / MISSED), and ends with
``raise SystemExit(judge.verdict())``. ``--goal NAME=LIMIT`` replaces a goal for one run (to check a
stricter one, or to prove that a miss really exits 1).
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass

from controller.shared_data import shared_data_missing


@dataclass(frozen=True, slots=True)
class Verdict:
    name: str
    value: float
    limit: float
    at_most: bool
    unit: str

    @property
    def met(self) -> bool:
        if not math.isfinite(self.value):
            return False
        return self.value <= self.limit if self.at_most else self.value >= self.limit

    def line(self) -> str:
        relation = "<=" if self.at_most else ">="
        mark = "ok" if self.met else "MISSED"
        return f"goal {self.name}: {self.value:.4g}{self.unit} (goal {relation} {self.limit:g}{self.unit}) {mark}"


def stop_without_shared_data(bench: str) -> None:
    """End the run with exit 2 when ../shared/data is absent: a bench that reads it has nothing to measure."""
    missing = shared_data_missing()
    if missing:
        print(f"{bench}: {missing}; nothing to measure", file=sys.stderr)
        raise SystemExit(2)


def add_goal_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--goal",
        action="append",
        default=[],
        metavar="NAME=LIMIT",
        help="replace one goal for this run (repeatable), e.g. --goal tick_compute_p99_ms=0.5",
    )


class Judge:
    """Collects each figure against its goal; ``verdict()`` prints the summary and returns the exit code."""

    def __init__(self, bench: str, overrides: list[str] | None = None, expects_goals: bool = True) -> None:
        """``expects_goals=False`` for a run that only prints tables (a bench's diagnosis part alone): judging
        nothing is then its verdict, exit 0; otherwise a run that judged nothing failed to measure, exit 1."""
        self.bench = bench
        self.expects_goals = expects_goals
        self.verdicts: list[Verdict] = []
        self._overrides: dict[str, float] = {}
        for item in overrides or []:
            name, sep, limit = item.partition("=")
            try:
                self._overrides[name.strip()] = float(limit)
            except ValueError:
                sep = ""
            if not sep:
                raise SystemExit(f"{bench}: --goal {item!r}: expected NAME=NUMBER, e.g. tick_compute_p99_ms=1.0")

    def at_most(self, name: str, value: float, limit: float, unit: str = "") -> bool:
        return self._record(Verdict(name, float(value), self._overrides.get(name, limit), True, unit))

    def at_least(self, name: str, value: float, limit: float, unit: str = "") -> bool:
        return self._record(Verdict(name, float(value), self._overrides.get(name, limit), False, unit))

    def _record(self, verdict: Verdict) -> bool:
        self.verdicts.append(verdict)
        print(verdict.line(), flush=True)
        return verdict.met

    def verdict(self) -> int:
        """0 when every goal was met, 1 otherwise (a goal overridden but never measured is a miss too, and so is
        a run that expected goals and judged none)."""
        unknown = sorted(set(self._overrides) - {v.name for v in self.verdicts})
        missed = [v for v in self.verdicts if not v.met]
        if self.verdicts:
            print(f"\n{self.bench}: {len(self.verdicts) - len(missed)} of {len(self.verdicts)} goals met", flush=True)
        elif self.expects_goals:
            print(f"\n{self.bench}: no goal was measured, nothing judged", flush=True)
        else:
            print(f"\n{self.bench}: tables only, no goals in this run", flush=True)
        for v in missed:
            print(f"  MISSED {v.line()}", file=sys.stderr)
        if unknown:
            print(f"  --goal names nothing this run measured: {', '.join(unknown)}", file=sys.stderr)
        return 1 if missed or unknown or (self.expects_goals and not self.verdicts) else 0
