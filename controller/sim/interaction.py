"""The synthetic hand's whole interaction (appear, draw, OK, OK, lower) written as a replayable recording.

One recipe for the tools that replay it in real time (the daemon benchmark, the view's screenshots and
browser test): the demo's hand, optionally after ``lead_s`` seconds with no hand in view. And the simulator's
seed for a scripted interaction, so that each one the benchmarks fly meets a drift draw of its own.
"""

from __future__ import annotations

import dataclasses
import zlib
from pathlib import Path

from controller.perception.camera import CameraModel
from controller.perception.recording import SYNTHETIC_PREFIX, RecordingWriter
from controller.sim.synthetic_hand import shape_path, synthesize


def write_interaction(path: Path, camera: CameraModel, shape: str = "figure8", lead_s: float = 0.0) -> Path:
    """Write the scripted interaction drawing ``shape`` to ``path``; the hand appears ``lead_s`` after the start."""
    t_s, path_m = shape_path(shape)
    synth = synthesize(t_s, path_m, script="full", camera=camera, noise_px=1.0, dropout=0.02, seed=7)
    with RecordingWriter(path, camera, source=f"{SYNTHETIC_PREFIX}{shape}") as writer:
        for frame in synth.frames:
            writer.write(frame if lead_s == 0.0 else dataclasses.replace(frame, t_s=frame.t_s + lead_s))
    return path


def simulator_seed(shape: str, seed: int) -> int:
    """The simulator's seed (``sim:SEED``) for the scripted interaction of ``shape`` at synthetic seed ``seed``.

    Each run then meets its own drift and noise draw, as flights in the real world do, where one seed for
    every run would measure one draw 48 times. Derived from the shape's name and the seed alone (stable
    across processes and however the shapes are listed), so a run is reproduced by ``--backend sim:SEED``.
    """
    return zlib.crc32(f"{shape}/{seed}".encode()) % 1_000_000
