"""A DJI Ryze Tello as physics: what the drone does with its commands, with explicit times, no clock.

The model (docs/simulator.md has the figures and the reasons):
- Velocity: each axis follows ``gain * command`` through a first-order lag (time constant
  ``velocity_time_constant_s``), integrated exactly between events. ``gain`` is the seed's measured
  0.78: a commanded 15 cm/s flew at about 11.7 cm/s.
- Deadband: each velocity channel flies ``|rc| - deadband_mps`` in the rc's direction, nothing inside it
  (default 0): the seed's 11.7 cm/s for 15 fits a unit gain behind 3.3 cm/s as well as the gain 0.78.
- Delay: an rc takes effect ``command_delay_s`` after it was sent (the Wi-Fi link plus the drone's
  own processing: a pure dead time, the rc's order kept); the auto-land timer counts it at once.
- Drift: an Ornstein-Uhlenbeck ground velocity per horizontal axis (std ``drift_mps``, correlation
  time ``drift_time_constant_s``), piecewise constant on a fixed 0.1 s grid, so the flown path does
  not depend on how often ``advance`` is called; plus a steady one of ``drift_bias_mps`` (default 0) in
  a direction drawn per flight. Both are 0 on the floor and start with the flight.
- rc arrives in device units (integers, cm/s, -100..100, body frame: lr = right, fb = forward,
  ud = up; yaw in deg/s) and holds until the next rc, as on the real drone.
- Telemetry (``state_fields``) has exactly the Tello state-string fields and units, with white noise
  on the velocities (``velocity_noise_mps``) and heights (``height_noise_m``), quantised as the drone
  quantises them (vgx/vgy/vgz integer dm/s, h/tof integer cm). The speeds go to whole dm/s by
  ``speed_report_rounding``: to the nearest (default) or truncated toward zero (``int``), a sign-dependent
  bias of up to a cell the estimator must read by the same rule.
- Takeoff rises to ``takeoff_height_m`` in ``takeoff_duration_s``; landing descends in
  ``land_duration_s``; no command for ``auto_land_after_s`` while airborne lands the drone (any
  command counts, rc included); takeoff below ``takeoff_min_battery_pct`` is refused ('error motor
  stop'); the battery drains (faster with motors on) and below ``auto_land_battery_pct`` the drone
  lands itself.

Sign conventions of the reported state (the Tello backend converts them back):
- vgx = forward, vgy = right, vgz = DOWN (forward-right-down, the aerospace body convention), in the
  takeoff-heading frame, dm/s. So drone-frame velocity (right, forward, up) = (vgy, vgx, -vgz) / 10.
- agx/agy/agz: specific force in 0.001 g, forward-right-down body axes: at rest agz = -1000.
- pitch > 0 nose up (accelerating forward pitches the nose down), roll > 0 right side down, yaw > 0
  clockwise seen from above (the direction ``cw`` and positive rc yaw turn), all in degrees.
- h: height above the takeoff point, cm; tof: distance to the floor, cm (never below 10, as the
  real sensor); baro: pressure altitude in metres, 2 decimals; time: seconds with motors on.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from controller.messages import FlightPhase, FloatArray
from controller.profile import SimProfile

StateValue = int | float | str
GRAVITY_MPS2 = 9.81
RC_LIMIT = 100
DRIFT_STEP_S = 0.1  # the drift velocity changes on this fixed grid
MAX_SUBSTEP_S = 0.02  # yaw rotates the body frame: integrate in short pieces while it turns
MIN_FLYING_HEIGHT_M = 0.2  # the Tello's downward sensor stops a descent about here
BARO_GROUND_M = 0.0  # pressure altitude of the floor in the simulated room
BATTERY_TOLERANCE_PCT = 1e-9
NOISE_BLOCK = 256  # standard normals drawn at once for the telemetry's noise
_AIRBORNE = (FlightPhase.TAKING_OFF, FlightPhase.FLYING, FlightPhase.LANDING)


def _smoothstep(u: float) -> tuple[float, float]:
    """Value and derivative of 3u^2 - 2u^3 on [0, 1]: a rest-to-rest ramp."""
    u = min(max(u, 0.0), 1.0)
    return 3.0 * u * u - 2.0 * u**3, 6.0 * u * (1.0 - u)


def _deadbanded(command_mps: float, deadband_mps: float) -> float:
    """What the flight controller makes of one channel's commanded speed: its first ``deadband_mps`` fly nothing."""
    if command_mps > deadband_mps:
        return command_mps - deadband_mps
    if command_mps < -deadband_mps:
        return command_mps + deadband_mps
    return 0.0


def _cos_sin(yaw_deg: float) -> tuple[float, float]:
    """Cosine and sine of the heading; at heading 0 (the loop never turns the drone) without the three calls,
    the same values."""
    if yaw_deg == 0.0:
        return 1.0, 0.0
    yaw_rad = math.radians(yaw_deg)
    return math.cos(yaw_rad), math.sin(yaw_rad)


def format_state(fields: dict[str, StateValue]) -> str:
    """The Tello state string for ``fields`` (from ``state_fields``), byte for byte as the drone sends it."""
    f = fields
    return (
        f"mid:{f['mid']};x:{f['x']};y:{f['y']};z:{f['z']};mpry:{f['mpry']};"
        f"pitch:{f['pitch']};roll:{f['roll']};yaw:{f['yaw']};vgx:{f['vgx']};vgy:{f['vgy']};vgz:{f['vgz']};"
        f"templ:{f['templ']};temph:{f['temph']};tof:{f['tof']};h:{f['h']};bat:{f['bat']};"
        f"baro:{float(f['baro']):.2f};time:{f['time']};"
        f"agx:{float(f['agx']):.2f};agy:{float(f['agy']):.2f};agz:{float(f['agz']):.2f};\r\n"
    )


class TelloPhysics:
    """One simulated Tello. Call ``advance(t_s)`` or any command with the current time; times never go back.

    Truth (``position_m``, ``velocity_mps``) is in the drone frame: right, forward, up, metres, origin
    on the floor at the takeoff point, axes of the takeoff heading. ``seed`` (default: ``sim.seed``)
    makes drift and telemetry noise repeat exactly; each flight draws them afresh from (seed, flight
    number) at its takeoff, so a plan flown by ``handpilot run`` after a minute of drawing and by
    ``handpilot fly`` at once meets the same drift and noise.
    """

    def __init__(self, sim: SimProfile, seed: int | None = None) -> None:
        self.sim = sim
        # The drift's exact discretisation on its fixed grid: the share of the last step kept, and the
        # shock's scale against the stationary spread (constants of the profile, taken once).
        self._drift_keep = math.exp(-DRIFT_STEP_S / sim.drift_time_constant_s)
        self._drift_shock_scale = math.sqrt(1.0 - self._drift_keep * self._drift_keep)
        # The battery level the drone lands itself at; within rounding of it counts: an event a few ulp ahead
        # falls on the current time, and the physics would never step past it.
        self._auto_land_at_pct = sim.auto_land_battery_pct + BATTERY_TOLERANCE_PCT
        self._seed = sim.seed if seed is None else seed
        # the speeds' rule to whole dm/s (``int`` truncates toward zero)
        self._to_whole_dm_s = int if sim.speed_report_rounding == "toward_zero" else round
        self._flights = 0
        self._draw_streams()
        self._t_s = 0.0
        self._phase = FlightPhase.LANDED
        # Three-vectors as plain floats: the simulator runs inside the loop's tick, where numpy's
        # per-call overhead on three numbers cost more than the arithmetic.
        self._position_m = [0.0, 0.0, 0.0]
        self._air_velocity_mps = [0.0, 0.0, 0.0]  # the lagged response to commands, drone frame
        self._acceleration_mps2 = [0.0, 0.0, 0.0]
        self._drift_mps = [0.0, 0.0, 0.0]  # horizontal only; z stays 0: the wander plus the bias
        self._drift_integral_m = [0.0, 0.0]  # the drift's share of the position since this flight's takeoff
        self._wander_mps = (0.0, 0.0)  # the Ornstein-Uhlenbeck part
        # The drift's steps taken; the next is due at (steps + 1) * DRIFT_STEP_S, a product, not a running sum: a
        # sum wanders off the grid (2 ns after an hour, 0.3 us after eleven), off the telemetry's instants with it,
        # and each sample then costs the loop an integration step more.
        self._drift_steps = 0
        self._next_drift_s = DRIFT_STEP_S
        self._rc_body_mps = (0.0, 0.0, 0.0)  # commanded right, forward, up in the body frame
        self._yaw_rate_dps = 0.0
        self._rc_in_flight: deque[tuple[float, tuple[float, float, float], float]] = deque()  # (at, body, yaw)
        self._yaw_deg = 0.0
        self._battery_pct = float(sim.battery_pct)
        self._flight_time_s = 0.0
        self._last_command_s = 0.0
        self._manoeuvre_start_s = 0.0
        self._manoeuvre_start_height_m = 0.0
        self.events: list[tuple[float, str]] = []  # (time, what happened): auto-land, low battery, ...

    # --- read-only state -------------------------------------------------------------------------

    @property
    def t_s(self) -> float:
        return self._t_s

    @property
    def phase(self) -> FlightPhase:
        return self._phase

    @property
    def position_m(self) -> FloatArray:
        return np.array(self._position_m)

    @property
    def velocity_mps(self) -> FloatArray:
        """True ground velocity: the commanded response plus drift."""
        return np.array(self._ground_velocity_list())

    @property
    def drift_velocity_mps(self) -> tuple[float, float, float]:
        """The drift in ``velocity_mps`` now (horizontal; z 0): the truth an instrument holds a drift estimate
        against (tools/bench/drift_calibration.py). Read off the loop: a tuple made per call."""
        x, y, z = self._drift_mps
        return x, y, z

    @property
    def drift_integral_m(self) -> tuple[float, float]:
        """How far the drift has carried the drone since this flight's takeoff (right, forward): the truth an
        instrument holds the drift filter's offset against (tools/bench/tracking_split.py)."""
        x, y = self._drift_integral_m
        return x, y

    def truth(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """``position_m`` and ``velocity_mps`` as plain floats (the loop keeps them every tick: no arrays made)."""
        (x, y, z), (vx, vy, vz) = self._position_m, self._ground_velocity_list()
        return (x, y, z), (vx, vy, vz)

    @property
    def battery_pct(self) -> float:
        return self._battery_pct

    @property
    def height_m(self) -> float:
        return self._position_m[2]

    @property
    def yaw_deg(self) -> float:
        return self._yaw_deg

    @property
    def flight_time_s(self) -> float:
        return self._flight_time_s

    @property
    def last_command_s(self) -> float:
        return self._last_command_s

    # --- commands (device semantics) -------------------------------------------------------------

    def note_command(self, t_s: float) -> None:
        """Any command the drone received (queries included): resets the auto-land timer."""
        self.advance(t_s)
        self._last_command_s = t_s

    def takeoff(self, t_s: float) -> str | None:
        """Start a takeoff; returns None when accepted, else the drone's refusal (e.g. 'error motor stop')."""
        self.note_command(t_s)
        if self._phase in _AIRBORNE:
            return "error already flying"
        if self._battery_pct < self.sim.takeoff_min_battery_pct:
            return "error motor stop"
        self._begin(FlightPhase.TAKING_OFF)
        self._yaw_deg = 0.0
        self._flights += 1
        self._drift_integral_m = [0.0, 0.0]
        self._draw_streams()
        return None

    def _draw_streams(self) -> None:
        """The drift and noise streams of this flight (flight 0: on the ground before the first takeoff)."""
        streams = np.random.SeedSequence([self._seed, self._flights]).spawn(3)
        self._drift_rng = np.random.default_rng(streams[0])
        self._noise_rng = np.random.default_rng(streams[1])
        # (a stream of its own: the first two draw what they drew before the bias existed)
        heading_rad = float(np.random.default_rng(streams[2]).uniform(0.0, 2.0 * math.pi))
        bias_mps = self.sim.drift_bias_mps
        self._bias_mps = (bias_mps * math.cos(heading_rad), bias_mps * math.sin(heading_rad))
        self._noise_block: list[float] = []  # the noise stream's standard normals, drawn ahead in blocks
        self._noise_next = 0  # the block's first normal not taken yet

    def land(self, t_s: float) -> str | None:
        """Start landing; None when accepted, else a refusal (not flying)."""
        self.note_command(t_s)
        if self._phase not in (FlightPhase.FLYING, FlightPhase.TAKING_OFF):
            return "error not flying" if self._phase != FlightPhase.LANDING else None
        self._begin(FlightPhase.LANDING)
        return None

    def emergency(self, t_s: float) -> None:
        """Motors off now: the drone drops to the floor and stays there until the next takeoff."""
        self.note_command(t_s)
        if self._phase in _AIRBORNE:
            self.events.append((t_s, "emergency"))
        self._phase = FlightPhase.EMERGENCY
        self._position_m[2] = 0.0
        self._air_velocity_mps = [0.0, 0.0, 0.0]
        self._acceleration_mps2 = [0.0, 0.0, 0.0]
        self._rc_body_mps = (0.0, 0.0, 0.0)
        self._yaw_rate_dps = 0.0
        self._rc_in_flight.clear()

    def rc(self, t_s: float, lr_cm_s: int, fb_cm_s: int, ud_cm_s: int, yaw_dps: int) -> None:
        """``rc a b c d``: body-frame velocity in cm/s (and yaw rate), each clamped to -100..100; holds until the next.

        It takes effect ``command_delay_s`` later, and only if the drone is flying then.
        """
        self.advance(t_s)  # ``note_command``, written out (as the clamps below: an rc comes every tick, where calls
        self._last_command_s = t_s  # are the cost)
        # Clamped by comparisons, not max(min()): the same values.
        lr, fb, ud, yaw = int(lr_cm_s), int(fb_cm_s), int(ud_cm_s), int(yaw_dps)
        lr = RC_LIMIT if lr > RC_LIMIT else -RC_LIMIT if lr < -RC_LIMIT else lr
        fb = RC_LIMIT if fb > RC_LIMIT else -RC_LIMIT if fb < -RC_LIMIT else fb
        ud = RC_LIMIT if ud > RC_LIMIT else -RC_LIMIT if ud < -RC_LIMIT else ud
        yaw = RC_LIMIT if yaw > RC_LIMIT else -RC_LIMIT if yaw < -RC_LIMIT else yaw
        arrival_s = t_s + self.sim.command_delay_s
        body = (lr / 100.0, fb / 100.0, ud / 100.0)
        if self.sim.deadband_mps:
            body = (_deadbanded(body[0], self.sim.deadband_mps), _deadbanded(body[1], self.sim.deadband_mps),
                    _deadbanded(body[2], self.sim.deadband_mps))  # fmt: skip
        self._rc_in_flight.append((arrival_s, body, float(yaw)))
        if arrival_s <= self._t_s + 1e-12:  # no delay: it arrives now (``_apply_arrived_rc``'s test)
            self._apply_arrived_rc()

    # --- time ------------------------------------------------------------------------------------

    def advance(self, t_s: float) -> None:
        """Integrate to ``t_s`` (no-op when ``t_s`` is not later than the current time).

        The earliest of the step's ends is taken by comparisons, as min() and max() would take it: this runs
        several times a tick, where calls are the cost.
        """
        while self._t_s < t_s:
            # on the floor with no rc on its way, nothing is due by itself (``_next_event_s`` would say inf)
            idle = self._phase is FlightPhase.LANDED and not self._rc_in_flight
            event_s = math.inf if idle else self._next_event_s()
            end_s = self._next_drift_s if self._next_drift_s < t_s else t_s
            end_s = event_s if event_s < end_s else end_s
            if self._yaw_rate_dps != 0.0:
                substep_end_s = self._t_s + MAX_SUBSTEP_S
                end_s = substep_end_s if substep_end_s < end_s else end_s
            self._integrate(end_s - self._t_s)  # a step that is not forward integrates nothing
            self._t_s = self._t_s if self._t_s > end_s else end_s
            if self._t_s >= self._next_drift_s - 1e-12:
                self._step_drift()
            if self._rc_in_flight:  # else there is nothing to arrive
                self._apply_arrived_rc()
            if self._phase is not FlightPhase.LANDED:  # on the floor nothing happens by itself
                self._handle_events()

    def state_fields(self, t_s: float) -> dict[str, StateValue]:
        """The drone's state at ``t_s``: exactly the Tello state-string fields, in its units (see module doc)."""
        self.advance(t_s)
        noise_mps = self.sim.velocity_noise_mps
        right, forward, up, height = self._standard_normals(4)  # drawn right, forward, up, then the height's
        noise = (0.0 + noise_mps * right, 0.0 + noise_mps * forward, 0.0 + noise_mps * up)
        ground = self._ground_velocity_list()
        velocity = [ground[0] + noise[0], ground[1] + noise[1], ground[2] + noise[2]]
        height_cm = 100.0 * (self._position_m[2] + (0.0 + self.sim.height_noise_m * height))
        height_whole_cm = round(height_cm)
        forward, right = _cos_sin(self._yaw_deg)
        accel = self._acceleration_mps2
        a_fwd = accel[1] * forward + accel[0] * right  # into the body frame
        a_right = accel[0] * forward - accel[1] * right
        motors_on = self._phase in _AIRBORNE
        battery_pct = math.ceil(self._battery_pct - 1e-9)
        warming_c = int(self._flight_time_s / 20.0)
        temperature_c = 60 + (25 if warming_c > 25 else warming_c)  # min(25, ...), without the call
        to_whole = self._to_whole_dm_s
        return {
            "mid": -2,
            "x": -200,
            "y": -200,
            "z": -200,
            "mpry": "0,0,0",
            "pitch": round(-math.degrees(math.atan2(a_fwd, GRAVITY_MPS2))) if motors_on else 0,
            "roll": round(math.degrees(math.atan2(a_right, GRAVITY_MPS2))) if motors_on else 0,
            "yaw": round((self._yaw_deg + 180.0) % 360.0 - 180.0),
            "vgx": to_whole(10.0 * velocity[1]),
            "vgy": to_whole(10.0 * velocity[0]),
            "vgz": to_whole(-10.0 * velocity[2]),
            "templ": temperature_c,
            "temph": temperature_c + 3,
            "tof": height_whole_cm if height_whole_cm > 10 else 10,  # max(10, ...), without the call
            "h": (height_whole_cm if height_whole_cm > 0 else 0) if motors_on else 0,
            "bat": battery_pct if battery_pct > 0 else 0,  # max(0, ...), without the call
            "baro": round(BARO_GROUND_M + height_cm / 100.0, 2),
            "time": int(self._flight_time_s),
            "agx": round(1000.0 * a_fwd / GRAVITY_MPS2, 2),
            "agy": round(1000.0 * a_right / GRAVITY_MPS2, 2),
            "agz": round(-1000.0 - 1000.0 * accel[2] / GRAVITY_MPS2, 2),
        }

    # --- internals -------------------------------------------------------------------------------

    def _standard_normals(self, count: int) -> list[float]:
        """The noise stream's next ``count`` standard normals: the same values, in the same order, as drawing
        them one by one (``normal(0, s)`` is ``0 + s * standard_normal()``), at a fraction of the cost per value."""
        start = self._noise_next
        if start + count > len(self._noise_block):  # the block's rest, then a new block
            rest = self._noise_block[start:]
            self._noise_block = rest + self._noise_rng.standard_normal(NOISE_BLOCK).tolist()
            start = 0
        self._noise_next = start + count
        return self._noise_block[start : start + count]

    def _begin(self, phase: FlightPhase) -> None:
        self._phase = phase
        self._manoeuvre_start_s = self._t_s
        self._manoeuvre_start_height_m = self.height_m
        self._rc_body_mps = (0.0, 0.0, 0.0)
        self._yaw_rate_dps = 0.0
        self._rc_in_flight.clear()

    def _apply_arrived_rc(self) -> None:
        """The rc values whose delay has passed reach the flight controller (ignored unless flying).

        The acceleration answers at once (the lag starts from the new target), so a state taken at the
        instant an rc arrives already shows it, whether or not the physics is advanced past it.
        """
        arrived = False
        while self._rc_in_flight and self._rc_in_flight[0][0] <= self._t_s + 1e-12:
            _, body, yaw_dps = self._rc_in_flight.popleft()
            if self._phase == FlightPhase.FLYING:
                self._rc_body_mps = body
                self._yaw_rate_dps = yaw_dps
                arrived = True
        if arrived:
            cos_y, sin_y = _cos_sin(self._yaw_deg)
            tau_s = self.sim.velocity_time_constant_s
            (target_x, target_y, target_z), velocity = self._target_mps(cos_y, sin_y), self._air_velocity_mps
            self._acceleration_mps2 = [
                (target_x - velocity[0]) / tau_s,
                (target_y - velocity[1]) / tau_s,
                (target_z - velocity[2]) / tau_s,
            ]

    def _target_mps(self, cos_y: float, sin_y: float) -> tuple[float, float, float]:
        """What the lag tends to: the gain times the body-frame rc, turned into the drone frame."""
        gain = self.sim.velocity_gain
        lr, fb, ud = self._rc_body_mps
        return gain * (lr * cos_y + fb * sin_y), gain * (fb * cos_y - lr * sin_y), gain * ud

    def _ground_velocity_list(self) -> list[float]:
        air, drift = self._air_velocity_mps, self._drift_mps
        if self._phase == FlightPhase.TAKING_OFF or self._phase == FlightPhase.LANDING:
            return [air[0] + drift[0] + 0.0, air[1] + drift[1] + 0.0, air[2] + drift[2] + self._vertical_ramp_mps()]
        if self._phase == FlightPhase.FLYING:
            return [air[0] + drift[0], air[1] + drift[1], air[2] + drift[2]]
        return [0.0, 0.0, 0.0]

    def _vertical_ramp_mps(self) -> float:
        if self._phase == FlightPhase.TAKING_OFF:
            duration_s, rise_m = self.sim.takeoff_duration_s, self.sim.takeoff_height_m
        else:
            duration_s, rise_m = self.sim.land_duration_s, -self._manoeuvre_start_height_m
        if duration_s <= 0:
            return 0.0
        _, slope = _smoothstep((self._t_s - self._manoeuvre_start_s) / duration_s)
        return rise_m * slope / duration_s

    def _next_event_s(self) -> float:
        """The next time the phase may change by itself (manoeuvre end, idle auto-land, battery), not before now.

        The earliest is kept by comparisons, as min() would keep it (see ``advance``).
        """
        next_s = math.inf
        if self._rc_in_flight:
            arrival_s = self._rc_in_flight[0][0]
            next_s = arrival_s if arrival_s < next_s else next_s
        if self._phase == FlightPhase.TAKING_OFF:
            end_s = self._manoeuvre_start_s + self.sim.takeoff_duration_s
            next_s = end_s if end_s < next_s else next_s
        elif self._phase == FlightPhase.LANDING:
            end_s = self._manoeuvre_start_s + self.sim.land_duration_s
            next_s = end_s if end_s < next_s else next_s
        if self._phase in (FlightPhase.TAKING_OFF, FlightPhase.FLYING):
            auto_land_s = self._last_command_s + self.sim.auto_land_after_s
            next_s = auto_land_s if auto_land_s < next_s else next_s
            drain = self.sim.battery_drain_pct_per_min / 60.0
            if drain > 0 and not (self._battery_pct <= self._auto_land_at_pct):  # not yet at the auto-land level
                empty_s = self._t_s + (self._battery_pct - self.sim.auto_land_battery_pct) / drain
                next_s = empty_s if empty_s < next_s else next_s
        return self._t_s if self._t_s > next_s else next_s

    def _integrate(self, dt_s: float) -> None:
        if dt_s <= 0.0:
            return
        airborne = self._phase in _AIRBORNE
        drain = self.sim.battery_drain_pct_per_min if airborne else self.sim.battery_idle_drain_pct_per_min
        battery_pct = self._battery_pct - drain * dt_s / 60.0
        self._battery_pct = battery_pct if battery_pct > 0.0 else 0.0  # max(0.0, battery_pct), without the call
        if not airborne:
            return
        self._flight_time_s += dt_s
        cos_y, sin_y = _cos_sin(self._yaw_deg + 0.5 * self._yaw_rate_dps * dt_s)  # the heading mid-step
        self._yaw_deg += self._yaw_rate_dps * dt_s
        # Takeoff and landing ignore rc; the vertical ramp is added on top.
        target = self._target_mps(cos_y, sin_y) if self._phase == FlightPhase.FLYING else (0.0, 0.0, 0.0)
        tau_s = self.sim.velocity_time_constant_s
        decay = math.exp(-dt_s / tau_s)
        position, drift = self._position_m, self._drift_mps
        velocity, acceleration = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
        for axis in range(3):
            start_v, aim = self._air_velocity_mps[axis], target[axis]
            displacement = aim * dt_s + (start_v - aim) * tau_s * (1.0 - decay)
            velocity[axis] = aim + (start_v - aim) * decay
            acceleration[axis] = (aim - velocity[axis]) / tau_s
            position[axis] += displacement + drift[axis] * dt_s
        self._drift_integral_m[0] += drift[0] * dt_s
        self._drift_integral_m[1] += drift[1] * dt_s
        self._air_velocity_mps, self._acceleration_mps2 = velocity, acceleration
        if self._phase in (FlightPhase.TAKING_OFF, FlightPhase.LANDING):
            self._position_m[2] = self._ramp_height(self._t_s + dt_s)
            self._acceleration_mps2[2] = 0.0
        elif self._position_m[2] < MIN_FLYING_HEIGHT_M:
            self._position_m[2] = MIN_FLYING_HEIGHT_M
            self._air_velocity_mps[2] = max(self._air_velocity_mps[2], 0.0)

    def _ramp_height(self, t_s: float) -> float:
        if self._phase == FlightPhase.TAKING_OFF:
            duration_s, start_m, end_m = self.sim.takeoff_duration_s, 0.0, self.sim.takeoff_height_m
        else:
            duration_s, start_m, end_m = self.sim.land_duration_s, self._manoeuvre_start_height_m, 0.0
        value, _ = _smoothstep((t_s - self._manoeuvre_start_s) / duration_s) if duration_s > 0 else (1.0, 0.0)
        return start_m + (end_m - start_m) * value

    def _step_drift(self) -> None:
        """One Ornstein-Uhlenbeck step of the horizontal drift (exact discretisation), the bias on top."""
        keep = self._drift_keep
        shock = (self._drift_rng.normal(0.0, 1.0, 2) * self.sim.drift_mps * self._drift_shock_scale).tolist()
        if self._phase in _AIRBORNE:
            wander_x, wander_y = self._wander_mps
            self._wander_mps = (keep * wander_x + shock[0], keep * wander_y + shock[1])
            self._drift_mps = [self._wander_mps[0] + self._bias_mps[0], self._wander_mps[1] + self._bias_mps[1], 0.0]
        else:
            self._wander_mps = (0.0, 0.0)
            self._drift_mps = [0.0, 0.0, 0.0]
        self._drift_steps += 1
        self._next_drift_s = (self._drift_steps + 1) * DRIFT_STEP_S

    def _handle_events(self) -> None:
        t = self._t_s
        if self._phase == FlightPhase.TAKING_OFF and t >= self._manoeuvre_start_s + self.sim.takeoff_duration_s:
            self._phase = FlightPhase.FLYING
            self._position_m[2] = self.sim.takeoff_height_m
        elif self._phase == FlightPhase.LANDING and t >= self._manoeuvre_start_s + self.sim.land_duration_s:
            self._phase = FlightPhase.LANDED
            self._position_m[2] = 0.0
            self._air_velocity_mps = [0.0, 0.0, 0.0]
            self._acceleration_mps2 = [0.0, 0.0, 0.0]
            self._drift_mps = [0.0, 0.0, 0.0]
            self._wander_mps = (0.0, 0.0)
        if self._phase in (FlightPhase.TAKING_OFF, FlightPhase.FLYING):
            if t >= self._last_command_s + self.sim.auto_land_after_s:
                self.events.append((t, f"auto-land: no command for {self.sim.auto_land_after_s:g} s"))
                self._begin(FlightPhase.LANDING)
            elif self._battery_pct <= self._auto_land_at_pct:
                self.events.append((t, f"auto-land: battery {self._battery_pct:.1f}%"))
                self._begin(FlightPhase.LANDING)
