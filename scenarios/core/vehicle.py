"""The ego car's low-speed model: a kinematic bicycle with a simple longitudinal model.

Pure maths, no pybullet. Units: metres, seconds, radians; speed ``v`` is signed along the
car's x axis (negative when rolling backwards). The reference point of the pose is the
centre of the car's footprint (as CARLA's actor location); the bicycle integrates about the
rear axle, which lies ``rear_axle_offset`` behind that centre.

Model (documented in docs/world.md):
- Steering: the command steer in [-1, 1] maps linearly to the front-wheel angle,
  ``delta = steer * max_steer_angle`` (70 deg, CARLA's usual value, so the paper's 0.7 clamp
  gives 49 deg); the wheel angle follows the command at ``steer_rate`` at most.
  Turning radius of the rear axle: ``R = wheelbase / tan(delta)``.
- Drive: ``a_drive = throttle * max_drive_accel`` along the selected gear (forward or
  reverse); braking ``brake * max_brake_decel`` plus ``hand_brake_decel`` and rolling
  resistance ``c_rr * g`` oppose the motion and never reverse it.
- Governor (optional): |v| never exceeds ``speed_limit_kmh``: the drive force is trimmed to
  what holds the limit (both directions).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from scenarios.core.clock import PHYSICS_DT

G = 9.81


@dataclass(frozen=True)
class VehicleParams:
    length: float = 4.69  # m
    width: float = 1.85  # m
    wheelbase: float = 2.875  # m
    rear_axle_offset: float = 1.365  # m, rear axle behind the footprint centre
    max_steer_angle: float = math.radians(70.0)  # rad, wheel angle at steer = 1
    steer_rate: float = math.radians(300.0)  # rad/s, wheel-angle slew limit
    max_drive_accel: float = 4.0  # m/s^2 at throttle 1
    max_brake_decel: float = 8.0  # m/s^2 at brake 1
    hand_brake_decel: float = 4.0  # m/s^2
    c_rr: float = 0.015  # rolling-resistance coefficient
    dt: float = PHYSICS_DT  # s, physics tick (scenarios.core.clock)
    speed_limit_kmh: float | None = None  # governor, both directions

    def __post_init__(self) -> None:
        if self.wheelbase <= 0 or self.length <= 0 or self.width <= 0:
            raise ValueError("vehicle dimensions must be positive")
        if not 0 < self.max_steer_angle < math.pi / 2:
            raise ValueError("max_steer_angle must be in (0, pi/2) rad")
        if self.dt <= 0:
            raise ValueError("dt must be positive")
        if self.speed_limit_kmh is not None and self.speed_limit_kmh <= 0:
            raise ValueError("speed_limit_kmh must be positive or None")

    @property
    def rolling_decel(self) -> float:
        return self.c_rr * G

    def turning_radius(self, steer: float) -> float:
        """Radius (m) of the rear axle's circle at a constant steer command."""
        delta = abs(steer) * self.max_steer_angle
        return math.inf if delta == 0 else self.wheelbase / math.tan(delta)

    def centre_turning_radius(self, steer: float) -> float:
        """Radius (m) of the footprint centre's circle at a constant steer command."""
        r = self.turning_radius(steer)
        return math.inf if math.isinf(r) else math.hypot(r, self.rear_axle_offset)

    def stopping_distance(self, speed_mps: float, brake: float = 1.0) -> float:
        """Distance (m) to stop from ``speed_mps`` under constant ``brake`` (continuous time)."""
        decel = brake * self.max_brake_decel + self.rolling_decel
        return speed_mps ** 2 / (2 * decel)


@dataclass(frozen=True)
class VehicleState:
    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    v: float = 0.0  # m/s, signed along the car's x axis
    wheel_angle: float = 0.0  # rad, current front-wheel angle
    accel: float = 0.0  # m/s^2, longitudinal, last tick
    yaw_rate: float = 0.0  # rad/s, last tick

    @property
    def speed_kmh(self) -> float:
        return abs(self.v) * 3.6

    @property
    def lateral_accel(self) -> float:
        return self.v * self.yaw_rate


def step(p: VehicleParams, s: VehicleState, throttle: float, brake: float, steer: float,
         reverse: bool, hand_brake: bool = False) -> VehicleState:
    """Advance the car by one physics tick ``p.dt``."""
    throttle = min(max(float(throttle), 0.0), 1.0)
    brake = min(max(float(brake), 0.0), 1.0)
    steer = min(max(float(steer), -1.0), 1.0)
    dt = p.dt

    target = steer * p.max_steer_angle
    dmax = p.steer_rate * dt
    wheel = s.wheel_angle + min(max(target - s.wheel_angle, -dmax), dmax)

    direction = -1.0 if reverse else 1.0
    v = s.v
    limit = None if p.speed_limit_kmh is None else p.speed_limit_kmh / 3.6
    drive = throttle * p.max_drive_accel * direction
    v_new = v + drive * dt
    resist = brake * p.max_brake_decel + p.rolling_decel + (p.hand_brake_decel if hand_brake
                                                             else 0.0)
    if v_new != 0.0:
        dv = resist * dt
        v_new = math.copysign(max(abs(v_new) - dv, 0.0), v_new) if abs(v_new) > dv else 0.0
        if v != 0.0 and v_new * v < 0:
            v_new = 0.0
    if limit is not None:  # governor: the drive never pushes |v| past the limit
        v_new = min(max(v_new, -limit), limit)

    # Rear-axle kinematic bicycle, integrated at the tick's mean speed.
    v_mean = 0.5 * (v + v_new)
    yaw_rate = v_mean * math.tan(wheel) / p.wheelbase
    yaw_new = s.yaw + yaw_rate * dt
    rx = s.x - p.rear_axle_offset * math.cos(s.yaw)
    ry = s.y - p.rear_axle_offset * math.sin(s.yaw)
    if abs(yaw_rate) > 1e-9:
        r = v_mean / yaw_rate  # exact arc for this tick
        rx += r * (math.sin(yaw_new) - math.sin(s.yaw))
        ry -= r * (math.cos(yaw_new) - math.cos(s.yaw))
    else:
        rx += v_mean * dt * math.cos(s.yaw)
        ry += v_mean * dt * math.sin(s.yaw)
    yaw_new = (yaw_new + math.pi) % (2 * math.pi) - math.pi
    x = rx + p.rear_axle_offset * math.cos(yaw_new)
    y = ry + p.rear_axle_offset * math.sin(yaw_new)
    return VehicleState(x, y, yaw_new, v_new, wheel, (v_new - v) / dt, yaw_rate)


def at_pose(x: float, y: float, yaw: float) -> VehicleState:
    return VehicleState(x=x, y=y, yaw=yaw)


def with_params(p: VehicleParams, **changes) -> VehicleParams:
    return replace(p, **changes)
