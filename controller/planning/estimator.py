"""Where the drone is, from what it reports: dead reckoning, and a command-aided refinement of it.

The Tello reports ground velocity in integer dm/s and height in integer cm (10 Hz). Integrating the
velocities (``PositionEstimator``) is the plain dead reckoning: drift-free in z (height is absolute)
but in x/y every 0.1 m/s quantum of rounding integrates into position error.

``CommandAidedEstimator`` adds what the controller knows, the commands it sent: the drone's velocity
is modelled as ``gain * lag(command)`` (first-order lag, the gain learned online per axis by
recursive least squares from the reported velocities), and the reported velocities only correct the
model's slow residual (drift, model error) through a low-pass filter. The model carries the fast
part, so quantisation noise averages out instead of being integrated sample by sample.
"""

from __future__ import annotations

import math

import numpy as np

from controller.messages import FloatArray, Telemetry

MIN_GAIN = 0.3
MAX_GAIN = 2.0


class PositionEstimator:
    """Dead reckoning: x, y integrate the reported velocities (trapezoid), z is the reported height."""

    def __init__(self, start_m: FloatArray | None = None) -> None:
        self._position_m: FloatArray | None = None if start_m is None else np.array(start_m, dtype=np.float64)
        self._last: Telemetry | None = None

    @property
    def position_m(self) -> FloatArray | None:
        """The estimate (drone frame, metres), None before any airborne telemetry."""
        return None if self._position_m is None else self._position_m.copy()

    def reset(self, position_m: FloatArray) -> None:
        self._position_m = np.array(position_m, dtype=np.float64)

    def update(self, telemetry: Telemetry) -> FloatArray | None:
        """Fold in one telemetry value (repeats of the same sample are ignored)."""
        last = self._last
        if last is not None and telemetry.t_s <= last.t_s:
            return self.position_m
        if self._position_m is None:
            self._position_m = np.array([0.0, 0.0, telemetry.height_m])
        elif last is not None and telemetry.airborne:
            dt_s = telemetry.t_s - last.t_s
            mean_v = 0.5 * (np.array(last.velocity_mps[:2]) + np.array(telemetry.velocity_mps[:2]))
            self._position_m[:2] += mean_v * dt_s
        self._position_m[2] = telemetry.height_m
        self._last = telemetry
        return self.position_m


class CommandAidedEstimator:
    """Position from sent commands through a learned drone model, corrected slowly by telemetry.

    ``propagate(t_s, command_mps)`` moves the model to ``t_s`` with the command held since the last
    call and then holds ``command_mps`` (the velocity actually sent, after rc rounding and clamping);
    ``correct(telemetry)`` folds in a new telemetry sample.
    """

    def __init__(
        self,
        start_m: FloatArray,
        t_s: float,
        *,
        lag_s: float,
        initial_gain: float = 1.0,
        bias_time_constant_s: float = 3.0,
        gain_memory_s: float = 20.0,
        height_weight: float = 0.3,
    ) -> None:
        self._position_m = np.array(start_m, dtype=np.float64)
        self._t_s = t_s
        self._lag_s = lag_s
        self._model_mps = np.zeros(3)  # lag(command) with unit gain
        self._command_mps = np.zeros(3)
        self._gain = np.full(3, initial_gain)
        self._bias_mps = np.zeros(3)
        self._bias_time_constant_s = bias_time_constant_s
        self._gain_memory_s = gain_memory_s
        self._height_weight = height_weight
        self._sum_ym = np.zeros(3)  # discounted sums for the least-squares gain
        self._sum_mm = np.zeros(3)
        self._last_telemetry_s = -math.inf

    @property
    def position_m(self) -> FloatArray:
        return self._position_m.copy()

    @property
    def gain(self) -> FloatArray:
        """The learned velocity gain per axis (flown / commanded)."""
        return self._gain.copy()

    def velocity_mps(self) -> FloatArray:
        """The modelled ground velocity now."""
        return self._gain * self._model_mps + self._bias_mps

    def propagate(self, t_s: float, command_mps: FloatArray | None = None) -> None:
        dt_s = t_s - self._t_s
        if dt_s > 0.0:
            decay = math.exp(-dt_s / self._lag_s)
            u = self._command_mps
            displacement = u * dt_s + (self._model_mps - u) * self._lag_s * (1.0 - decay)
            self._position_m += self._gain * displacement + self._bias_mps * dt_s
            self._model_mps = u + (self._model_mps - u) * decay
            self._t_s = t_s
        if command_mps is not None:
            self._command_mps = np.array(command_mps, dtype=np.float64)

    def correct(self, telemetry: Telemetry) -> None:
        """Learn the gain and the slow residual from the reported velocity; pull z to the reported height."""
        if telemetry.t_s <= self._last_telemetry_s or not telemetry.airborne:
            return
        dt_s = 0.1 if math.isinf(self._last_telemetry_s) else telemetry.t_s - self._last_telemetry_s
        self._last_telemetry_s = telemetry.t_s
        measured = np.array(telemetry.velocity_mps, dtype=np.float64)
        keep = math.exp(-dt_s / self._gain_memory_s)
        self._sum_ym = keep * self._sum_ym + measured * self._model_mps
        self._sum_mm = keep * self._sum_mm + self._model_mps**2
        informed = self._sum_mm > 0.05  # enough excitation (m^2/s^2 summed) to trust a gain
        self._gain[informed] = np.clip(self._sum_ym[informed] / self._sum_mm[informed], MIN_GAIN, MAX_GAIN)
        residual = measured - self._gain * self._model_mps
        self._bias_mps += (1.0 - math.exp(-dt_s / self._bias_time_constant_s)) * (residual - self._bias_mps)
        self._bias_mps[2] = 0.0  # z has an absolute measurement instead
        self._position_m[2] += self._height_weight * (telemetry.height_m - self._position_m[2])
