"""The interaction benches fly each scripted run on a simulator seed of its own (one drift draw per run, not one)."""

from __future__ import annotations

import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1] / "tools" / "bench"
if str(BENCH) not in sys.path:
    sys.path.insert(0, str(BENCH))

import interactions  # noqa: E402  (tools/bench/interactions.py, beside goals.py)

from controller.sim.interaction import simulator_seed  # noqa: E402
from controller.sim.synthetic_hand import SHAPES  # noqa: E402


def test_that_every_scripted_run_has_its_own_simulator_seed_derived_from_shape_and_seed() -> None:
    seeds = [simulator_seed(shape, seed) for shape in SHAPES for seed in range(8)]
    assert len(set(seeds)) == len(seeds) == 48
    assert simulator_seed("circle", 3) == simulator_seed("circle", 3)  # the same run, the same draw
    assert simulator_seed("circle", 3) != simulator_seed("figure8", 3) != simulator_seed("figure8", 4)


def test_that_the_interactions_bench_flies_a_run_on_the_seed_it_is_given(tmp_path: Path) -> None:
    result = interactions.make("circle", 1, "full", 1.5, 0.03, 0.0)
    flights = {}
    for name, seed in (("a", simulator_seed("circle", 1)), ("again", simulator_seed("circle", 1)), ("b", 0)):
        (tmp_path / name).mkdir()
        flights[name] = interactions.fly(result, tmp_path / name, seed)
    assert all(f["exit_reason"] == "flight complete" for f in flights.values()), flights
    assert flights["a"]["tracking_rmse_m"] == flights["again"]["tracking_rmse_m"]  # reproduced by its seed
    assert flights["a"]["tracking_rmse_m"] != flights["b"]["tracking_rmse_m"]  # another seed, another drift draw
