"""Closed-loop tracking of a planned path at the 10 Hz decision rate, on the paper's grid.

Steering: the rear axle follows the leg like a unicycle in the travel frame,
``kappa = kappa_ref(s + preview) - e_y / l^2 - 2 e_psi / l`` (critically damped in arc length
with length scale ``l``), turned into a wheel angle, then sigma-delta quantised: the rounding
error of each 0.1 step is carried to the next decision, so the mean applied steer equals the
desired one. In the last ``fine_length`` metres the steer step is picked to bring the heading
error closest to zero over the next decision, which is what pins the final yaw.

Speed: a target speed per point (cruise, turn, creep) and a braking envelope to the leg's end;
the brake goes to 1 when the predicted stop point is the leg's end, and the tracker moves to
the next leg once the car stands still.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controls.command import PAPER_GRID, Command, QuantGrid, quantise
from controls.expert.path import Leg
from scenarios.core.clock import CONTROL_DT
from scenarios.core.lot import wrap_angle
from scenarios.core.vehicle import VehicleParams, VehicleState

DECISION_DT = CONTROL_DT  # s, commands are decided at 10 Hz (scenarios.core.clock)
SETTLE_LENGTH = 0.8  # m after a turn still driven at the turn speed


@dataclass(frozen=True)
class TrackerConfig:
    length_scale: float = 0.9  # m, steering feedback l
    preview_s: float = 0.12  # s of travel the curvature reference looks ahead (wheel slew)
    fine_length: float = 0.35  # m before the final stop with step-wise heading alignment
    creep_length: float = 0.55  # m before the final stop driven at creep speed
    approach_decel: float = 1.5  # m/s^2, braking envelope to a leg's end (< brake 0.2 gives)
    speed_gain: float = 3.0  # 1/s, speed error -> acceleration
    coast_band: float = 0.6  # m/s^2, decelerations below this coast instead of braking
    turn_curvature: float = 0.05  # 1/m, above this a point counts as turning
    stop_bias: float = 0.02  # m, aim this far past a leg's end (overshoot is easy to absorb)

    def __post_init__(self) -> None:
        for name in ("length_scale", "approach_decel", "speed_gain"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be positive")
        if self.preview_s < 0 or self.fine_length < 0 or self.coast_band < 0:
            raise ValueError("preview_s, fine_length and coast_band must be >= 0")


@dataclass(frozen=True)
class Speeds:
    """Target speeds, m/s."""

    forward: float
    turn: float
    straight: float
    creep: float


class Tracker:
    """Stateful follower of a list of legs; call :meth:`command` at 10 Hz."""

    def __init__(self, legs: list[Leg], params: VehicleParams, speeds: Speeds,
                 config: TrackerConfig = TrackerConfig(), grid: QuantGrid = PAPER_GRID):
        if not legs:
            raise ValueError("nothing to track: no legs")
        self.legs = legs
        self.params = params
        self.speeds = speeds
        self.cfg = config
        self.grid = grid
        self.leg_index = 0
        self._idx = 0  # nearest reference point on the current leg
        self._steer_residual = 0.0
        self._stopping = False
        self.done = False
        self._caps = [self._speed_caps(leg) for leg in legs]

    # --- helpers ------------------------------------------------------------------------
    def _speed_caps(self, leg: Leg) -> np.ndarray:
        s = self.speeds
        if leg.direction > 0:
            return np.full(len(leg.s), s.forward)
        turning = np.abs(leg.curvature) > self.cfg.turn_curvature
        # keep the turn speed for a while after the turn: the heading is still settling
        last_turn = np.maximum.accumulate(np.where(turning, leg.s, -np.inf))
        settle = leg.s - last_turn <= SETTLE_LENGTH
        return np.where(settle, s.turn, s.straight)

    def _locate(self, leg: Leg, rx: float, ry: float) -> int:
        lo = max(self._idx - 25, 0)
        hi = min(self._idx + 250, len(leg.s))
        d2 = (leg.xy[lo:hi, 0] - rx) ** 2 + (leg.xy[lo:hi, 1] - ry) ** 2
        self._idx = lo + int(np.argmin(d2))
        return self._idx

    def _snap_steer(self, steer: float) -> float:
        return quantise(Command(steer=steer), self.grid).steer

    # --- the law ------------------------------------------------------------------------
    def command(self, st: VehicleState) -> Command:
        p, cfg = self.params, self.cfg
        if self.done:
            return quantise(Command(brake=1.0, reverse=self.legs[-1].direction < 0), self.grid)
        leg = self.legs[self.leg_index]
        reverse = leg.direction < 0
        speed = abs(st.v)

        if self._stopping:
            if speed > 1e-6:
                # wheels straight while braking: no heading change at the stop
                return quantise(Command(brake=1.0, steer=0.0, reverse=reverse), self.grid)
            self._stopping = False
            if self.leg_index + 1 < len(self.legs):
                self.leg_index += 1
                self._idx = 0
                self._steer_residual = 0.0
                leg = self.legs[self.leg_index]
                reverse = leg.direction < 0
            else:
                self.done = True
                return quantise(Command(brake=1.0, reverse=reverse), self.grid)

        rx = st.x - p.rear_axle_offset * math.cos(st.yaw)
        ry = st.y - p.rear_axle_offset * math.sin(st.yaw)
        i = self._locate(leg, rx, ry)
        h = leg.heading[i]
        tx, ty = math.cos(h), math.sin(h)
        dx, dy = rx - leg.xy[i, 0], ry - leg.xy[i, 1]
        s_now = leg.s[i] + dx * tx + dy * ty
        is_last = self.leg_index == len(self.legs) - 1
        remaining = leg.length + (0.0 if is_last else cfg.stop_bias) - s_now
        travel_yaw = st.yaw if leg.direction > 0 else st.yaw + math.pi
        e_y = -dx * ty + dy * tx
        e_psi = wrap_angle(travel_yaw - h)

        steer = self._steer(st, leg, s_now, e_y, e_psi, remaining)

        # speed
        stop_dist = p.stopping_distance(speed) + 0.5 * speed * DECISION_DT
        if remaining <= stop_dist:
            self._stopping = True
            return quantise(Command(brake=1.0, steer=steer, reverse=reverse), self.grid)
        is_last = self.leg_index == len(self.legs) - 1
        creep = self.speeds.creep
        cap = float(self._caps[self.leg_index][min(i, len(leg.s) - 1)])
        fine = cfg.creep_length if is_last else 0.0
        v_ref = min(cap, math.sqrt(creep ** 2 + 2 * cfg.approach_decel * max(remaining - fine, 0)))
        a_des = cfg.speed_gain * (v_ref - speed)
        throttle = brake = 0.0
        if a_des > 0:
            throttle = (a_des + p.rolling_decel) / p.max_drive_accel
            if speed < 1e-3 and throttle < self.grid.throttle_step:
                throttle = self.grid.throttle_step  # get rolling
        elif a_des < -cfg.coast_band:
            brake = -a_des / p.max_brake_decel
            brake = max(brake, self.grid.brake_step)
        return quantise(Command(throttle=throttle, brake=brake, steer=steer, reverse=reverse),
                        self.grid)

    def _steer(self, st: VehicleState, leg: Leg, s_now: float, e_y: float, e_psi: float,
               remaining: float) -> float:
        p, cfg = self.params, self.cfg
        speed = abs(st.v)
        is_last = self.leg_index == len(self.legs) - 1
        if is_last and remaining < cfg.fine_length:
            return self._fine_steer(st, leg, e_y, e_psi)
        s_prev = s_now + max(speed, 0.3) * cfg.preview_s
        j = min(int(np.searchsorted(leg.s, s_prev)), len(leg.s) - 1)
        ell = cfg.length_scale
        kappa = leg.curvature[j] - e_y / ell ** 2 - 2.0 * math.sin(e_psi) / ell
        wheel = math.atan(leg.direction * p.wheelbase * kappa)
        want = max(min(wheel / p.max_steer_angle, self.grid.steer_max), -self.grid.steer_max)
        acc = want + self._steer_residual
        q = self._snap_steer(acc)
        self._steer_residual = max(min(acc - q, self.grid.steer_step), -self.grid.steer_step)
        return q

    def _fine_steer(self, st: VehicleState, leg: Leg, e_y: float, e_psi: float) -> float:
        """Pick the grid steer whose yaw change over the next decision best cancels the heading
        error (the lateral error is settled by then; chasing it here would cost yaw)."""
        p = self.params
        v = max(abs(st.v), 0.05)
        target = 0.0
        best, best_err = 0.0, abs(e_psi - target)
        step = self.grid.steer_step
        for k in (-2, -1, 1, 2):
            q = k * step
            dpsi = leg.direction * v * math.tan(q * p.max_steer_angle) / p.wheelbase * DECISION_DT
            err = abs(e_psi + dpsi - target)
            if err < best_err - 1e-12:
                best, best_err = q, err
        self._steer_residual = 0.0
        return best
