"""Noise injection in the expert's own driving, in the manner of DART (Laskey et al., 2017).

The expert's command is perturbed before it is executed; the recorded label stays the
expert's label for the state the car actually reaches (the collector's labelling expert
answers ``Expert.label(state)`` at every frame, and it re-plans from wherever the car is).
So the data holds states off the expert's plan, each with the command that recovers from
it, at the cost of expert driving and with no policy needed.

**The spec** (``parking-collect --noise SPEC``): a named level or ``key=value`` pairs,
comma-separated, e.g. ``steer=0.2,throttle=0.1,hold=5,p=0.5``:

| key | meaning | default |
|---|---|---|
| ``steer`` | std of the steer offset, in the command's units (steer -1..1) | 0 |
| ``throttle`` | std of the pedal offset (throttle minus brake, 0..1) | 0 |
| ``hold`` | decisions (0.1 s each) one draw is held for | 5 |
| ``p`` | probability that a hold window is perturbed at all | 1 |

Levels: ``low`` = ``steer=0.1,throttle=0.05``, ``medium`` = ``steer=0.2,throttle=0.1``,
``high`` = ``steer=0.3,throttle=0.15`` (``hold=5,p=1``).

**The distribution.** Every ``hold`` decisions a window starts: with probability ``p`` an
offset pair is drawn, steer ~ N(0, steer^2) and pedal ~ N(0, throttle^2), else both are 0;
the pair is held for the window (a piecewise-constant disturbance: one draw per 0.1 s
would mostly cancel within the steering's slew). The executed command is the expert's
plus the offsets, steer clipped to -1..1, the pedal (throttle - brake) split back into
throttle (> 0) or brake (< 0), then quantised to the paper's grid like every command.
Decisions where the expert brakes are left as they are (a stop, the gear change, the final
hold in the slot), so the expert can still come to rest and park.

**Seeding.** Each attempt draws from ``numpy.random.default_rng((seed, slot, start,
attempt))`` with the route's scene seed, its target slot's row and column, its start index
and the attempt number of that route in this run: the same task spec gives the same noisy
route, whatever was collected before it.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, replace

from controls.command import Command, quantise
from scenarios.core.types import CannotDrive, Decision, Observation

LEVELS = {"low": "steer=0.1,throttle=0.05", "medium": "steer=0.2,throttle=0.1",
          "high": "steer=0.3,throttle=0.15"}


class NoiseSpecError(ValueError):
    """A --noise spec that cannot be read (one line for the user)."""


@dataclass(frozen=True)
class NoiseSpec:
    steer: float = 0.0  # std of the steer offset
    throttle: float = 0.0  # std of the pedal offset (throttle - brake)
    hold: int = 5  # decisions per draw
    p: float = 1.0  # probability a window is perturbed

    def __post_init__(self) -> None:
        for name in ("steer", "throttle"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0.0 <= v <= 1.0):
                raise NoiseSpecError(f"noise {name}={v!r}: give a std between 0 and 1")
        if not (isinstance(self.hold, int) and self.hold >= 1):
            raise NoiseSpecError(f"noise hold={self.hold!r}: give a whole number >= 1")
        if not (0.0 <= self.p <= 1.0):
            raise NoiseSpecError(f"noise p={self.p!r}: give a probability 0..1")
        if self.steer == 0.0 and self.throttle == 0.0:
            raise NoiseSpecError("noise: steer and throttle are both 0 (no noise)")

    @classmethod
    def parse(cls, text: str) -> "NoiseSpec":
        """``low`` / ``medium`` / ``high`` or ``steer=S,throttle=T[,hold=H][,p=P]``."""
        t = str(text).strip().lower()
        t = LEVELS.get(t, t)
        kw: dict = {}
        for part in filter(None, (s.strip() for s in t.split(","))):
            key, eq, val = part.partition("=")
            key = key.strip()
            if not eq or key not in ("steer", "throttle", "hold", "p"):
                raise NoiseSpecError(
                    f"noise {text!r}: {part!r} is not one of steer=, throttle=, hold=, p= "
                    f"(or a level: {', '.join(LEVELS)})")
            if key in kw:
                raise NoiseSpecError(f"noise {text!r}: {key} given twice")
            try:
                kw[key] = int(val) if key == "hold" else float(val)
            except ValueError:
                raise NoiseSpecError(f"noise {text!r}: {key}={val.strip()!r} is not a "
                                     "number") from None
        if not kw:
            raise NoiseSpecError(f"noise {text!r}: empty; give e.g. steer=0.2,throttle=0.1 "
                                 f"or a level ({', '.join(LEVELS)})")
        return cls(**kw)

    def __str__(self) -> str:
        """The canonical spec string (stored in the route file's ``noise`` attribute)."""
        return f"steer={self.steer:g},throttle={self.throttle:g},hold={self.hold},p={self.p:g}"


def route_seed(task, attempt: int) -> tuple[int, ...]:
    """The seed sequence of one attempt of a route (see the module's "Seeding")."""
    start = str(getattr(task, "start", ""))
    return (int(getattr(task, "seed", 0)), zlib.crc32(str(task.target_slot).encode()),
            zlib.crc32(start.encode()), int(attempt))


def perturb(cmd: Command, steer: float, pedal: float) -> tuple[Command, Command]:
    """(raw, executed): ``cmd`` plus the offsets, and that on the paper's grid. A braking
    command is left alone (both are ``cmd`` itself)."""
    if cmd.brake > 0 or cmd.hand_brake:
        return cmd, cmd
    a = cmd.throttle + pedal
    raw = Command(throttle=max(a, 0.0), brake=max(-a, 0.0),
                  steer=min(max(cmd.steer + steer, -1.0), 1.0), reverse=cmd.reverse)
    return raw, quantise(raw)


class NoisyDriver:
    """``base`` (the expert) decides; the executed command carries the spec's noise.

    The decision's ``command`` is the perturbed one (what the car executes and the route
    file records as ``command``); ``raw`` is the perturbed command before quantisation;
    ``expert_command`` keeps the base's clean command of the last decision. Build it as
    ``NoisyDriver(ExpertDriver(label=True), spec)`` so that the driving expert re-plans
    from wherever the noise put the car (a base that tracks its first plan only would
    drift). ``reset`` still refuses a route the expert has no plan for (``CannotDrive``),
    as the plain expert does.
    """

    uses_pygame = False

    def __init__(self, base, spec: NoiseSpec) -> None:
        self.base = base
        self.spec = spec
        self.name = getattr(base, "name", "expert")
        self.ticks_per_act = base.ticks_per_act
        self.noise_spec = str(spec)
        self._attempts: dict[str, int] = {}
        self._rng = None
        self._k = 0
        self._offset = (0.0, 0.0)
        self.expert_command: Command | None = None

    def connect(self) -> None:
        getattr(self.base, "connect", lambda: None)()

    def close(self) -> None:
        getattr(self.base, "close", lambda: None)()

    def reset(self, task, world) -> None:
        import numpy as np

        self.base.reset(task, world)
        expert = getattr(self.base, "expert", None)
        if expert is not None:
            from controls.expert import PlanningError

            try:
                expert.plan()  # the plain expert's rule: no plan from the start, no route
            except PlanningError as e:
                raise CannotDrive(str(e)) from None
        key = str(getattr(task, "route_id", task.target_slot))
        attempt = self._attempts.get(key, 0)
        self._attempts[key] = attempt + 1
        self._rng = np.random.default_rng(route_seed(task, attempt))
        self._k = 0
        self._offset = (0.0, 0.0)
        self.expert_command = None

    def _draw(self) -> tuple[float, float]:
        rng, s = self._rng, self.spec
        on = rng.random() < s.p
        steer, pedal = rng.normal(0.0, 1.0, 2)  # drawn always: the stream does not
        #                                          depend on p
        return (float(steer) * s.steer, float(pedal) * s.throttle) if on else (0.0, 0.0)

    def act(self, obs: Observation) -> Decision:
        d = self.base.act(obs)
        if self._k % self.spec.hold == 0:
            self._offset = self._draw()
        self._k += 1
        clean = d.command
        self.expert_command = clean
        raw, cmd = perturb(clean, *self._offset)
        if cmd is clean:
            return d
        return replace(d, command=cmd, raw=raw)
