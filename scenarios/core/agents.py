"""Moving people and cars in the lot: scripted per task, the same task gives the same motion.

A task that asks for agents (``TaskSpec.agents`` = N, 0..8) gets N of them, drawn by
:func:`for_task` from one ``random.Random`` keyed by the task's scene seed, target slot,
start pose and N (so the same task always moves them the same way, whoever drives). The
mix, in this order (the first N): a pedestrian crossing the aisle, a pedestrian who stops
at the aisle's edge and waits before crossing, the car that backs out of a slot and leaves
along the aisle, the car that drives down the aisle ahead of the ego, then more
pedestrians, alternately crossing and waiting (docs/scenarios.md, "Moving agents").

Agents are **scripted**, not reactive: each one's motion is a track of poses on a fixed
time grid (``GRID_S``), a pure function of the episode's time. They do not see the ego:
a pedestrian walks into a car that stands in its way. The judge's rule
(:class:`scenarios.core.goal.EpisodeJudge`): a contact that begins while the ego is moving is a
collision (CR, ``collided_with`` names the agent); one that begins while the ego stands
is the agent's, not the driver's, and does not end the episode.

Scripts are drawn so that no agent touches another, a parked car or the ego's start box
while it holds its start, and so that they meet the ego where it drives: pedestrians cross
on the column lines between the ego's start and the slots beyond its target (not the
target's own two lines, nor one through the ego's start box), inside the first ~10 s; the
leaving and the aisle car go the ego's way, ahead of it (a head-on meeting in a 5.4 m
aisle has no way out for either).
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

import numpy as np

from scenarios.core import lot
from scenarios.core.geometry import boxes_overlap_many, boxes_overlap_pairs
from scenarios.core.scene import CAR_COLOURS, CAR_MODEL_BY_NAME, obstacle_boxes, obstacles

PEDESTRIAN, CAR = "pedestrian", "car"
AGENT_KINDS = (PEDESTRIAN, CAR)
ROLES = ("crossing", "waiting", "leaving", "aisle")
MAX_AGENTS = 8
GRID_S = 0.1  # s between a track's poses
SCRIPT_S = 90.0  # s of motion scripted (longer than any episode's limit)
GONE_Z = -50.0  # where a gone agent's body waits, below the ground

PEDESTRIAN_HALF = (0.25, 0.3)  # m: half depth (along its walk), half shoulder width
PEDESTRIAN_HEIGHT = 1.75  # m
PEDESTRIAN_COLOURS = ((0.80, 0.20, 0.20), (0.20, 0.35, 0.75), (0.90, 0.75, 0.20),
                      (0.25, 0.60, 0.30), (0.55, 0.30, 0.60), (0.95, 0.55, 0.15))
AISLE_CENTRE_X = (lot.AISLE_X_MIN + lot.AISLE_X_MAX) / 2  # 285.45
_ORDER = ("crossing", "waiting", "leaving", "aisle")


@dataclass(frozen=True, eq=False)
class Agent:
    """One moving agent: what it is, its size, and its track (K, 4) [x, y, yaw, visible]
    on the ``GRID_S`` grid from t = 0 (yaw unwrapped, so it interpolates)."""

    name: str  # "pedestrian 1", "car 2-7" (the leaving car keeps its slot), "aisle car"
    kind: str  # PEDESTRIAN | CAR
    role: str  # one of ROLES
    half_length: float
    half_width: float
    height: float
    colour: tuple[float, float, float]
    model: str = ""  # a car's scenarios.core.scene.CarModel name
    replaces: str = ""  # the parked car's slot this agent is (the leaving car)
    track: np.ndarray = field(default_factory=lambda: np.zeros((1, 4)), repr=False)

    def pose_at(self, t: float) -> tuple[float, float, float, bool]:
        """(x, y, yaw, visible) at episode time ``t`` (s); after the script, its last."""
        tr = self.track
        u = max(t, 0.0) / GRID_S + 1e-9  # a frame time k * 0.1 s lands on row k
        i = int(u)
        if i >= len(tr) - 1:
            x, y, yaw, vis = tr[-1]
            return float(x), float(y), float(yaw), bool(vis > 0.5)
        f = u - i
        a, b = tr[i], tr[i + 1]
        return (float(a[0] + (b[0] - a[0]) * f), float(a[1] + (b[1] - a[1]) * f),
                float(a[2] + (b[2] - a[2]) * f), bool(a[3] > 0.5 and b[3] > 0.5))

    def velocity_at(self, t: float) -> tuple[float, float]:
        """(vx, vy) m/s over the grid step at ``t`` (what an observer of two frames sees)."""
        tr = self.track
        i = min(int(max(t, 0.0) / GRID_S), len(tr) - 2)
        if i < 0:
            return 0.0, 0.0
        d = (tr[i + 1] - tr[i]) / GRID_S
        return float(d[0]), float(d[1])

    @property
    def box(self) -> tuple[float, float]:
        return self.half_length, self.half_width

    def boxes(self) -> np.ndarray:
        """(K, 5) boxes [x, y, yaw, hl, hw] along the whole track (visible or not)."""
        k = len(self.track)
        return np.column_stack([self.track[:, :3], np.full(k, self.half_length),
                                np.full(k, self.half_width)])

    def to_dict(self) -> dict:
        """What a route file records of an agent (its attributes; the poses are per frame)."""
        return {"name": self.name, "kind": self.kind, "role": self.role,
                "half_length": self.half_length, "half_width": self.half_width,
                "height": self.height, "colour": list(self.colour), "model": self.model,
                "replaces": self.replaces}


def poses_at(agents, t: float) -> np.ndarray:
    """(N, 4) [x, y, yaw, visible] of every agent at ``t`` (the route file's frame row)."""
    return np.array([a.pose_at(t) for a in agents], dtype=float).reshape(-1, 4)


def check_count(n) -> int:
    """A task's agent count, 0..MAX_AGENTS (ValueError in one line otherwise)."""
    if isinstance(n, bool) or not isinstance(n, int) or not 0 <= n <= MAX_AGENTS:
        raise ValueError(f"agents must be an integer 0..{MAX_AGENTS}, got {n!r}")
    return n


def roles_for(n: int) -> tuple[str, ...]:
    """The roles of a task with ``n`` agents: the four kinds first, then pedestrians."""
    check_count(n)
    extra = tuple(("crossing", "waiting")[i % 2] for i in range(max(0, n - len(_ORDER))))
    return (_ORDER + extra)[:n]


# --------------------------------------------------------------------------- scripts
def for_task(task, spec) -> tuple[Agent, ...]:
    """The agents of ``task`` (a TaskSpec with ``agents``) in the scene ``spec``.

    Draws up to 60 candidate scripts from the task's own RNG and keeps the first with all
    N agents (else the fullest) in which no two agents touch, none touches a parked car, a
    streetlight or a kerb, and none touches the ego's start box in the first 2 s. An agent
    that no draw can place (no car to leave ahead of the ego, no room for the aisle car) is
    left out: ``len(for_task(...))`` may be less than N."""
    n = check_count(int(getattr(task, "agents", 0) or 0))
    if n == 0:
        return ()
    p = task.start_pose
    rng = random.Random(f"agents:{task.seed}:{task.target_slot}:{p.x:.3f}:{p.y:.3f}:"
                        f"{p.yaw:.4f}:{n}")
    statics = _static_boxes(spec)
    ego = np.array([[p.x, p.y, p.yaw, 2.45, 1.03]])
    roles = roles_for(n)
    best: list[Agent] = []
    for _ in range(60):
        agents = _draw(rng, roles, task, spec)
        if len(agents) > len(best) and _clear(agents, statics, ego):
            best = agents
            if len(best) == n:
                break
    return tuple(best)


def _draw(rng: random.Random, roles, task, spec) -> list[Agent]:
    """One candidate script. The cars first (the aisle car, then the leaving car, which
    waits for it to pass); then each pedestrian, who waits at the aisle's edge until the
    cars and the other pedestrians are clear of its way (checked on the script)."""
    p = task.start_pose
    d = 1.0 if math.sin(p.yaw) >= 0 else -1.0  # the ego's way along the aisle (+y / -y)
    target = lot.slot(task.target_slot)
    lines = _crossing_lines(p.y, target.y, d)
    rng.shuffle(lines)
    agents: list[Agent] = []
    if "aisle" in roles:
        car = _aisle_car(rng, p.y, d)
        agents += [car] if car is not None else []
    if "leaving" in roles:
        delay = 0.0
        draw = rng.getstate()
        while delay <= 12.0:
            rng.setstate(draw)
            car = _leaving_car(rng, spec, p.y, target, d, delay)
            if car is None or not _touches_any(car, agents):
                break
            delay += 0.5
        agents += [car] if car is not None and not _touches_any(car, agents) else []
    k = 0
    for role in roles:
        if role not in ("crossing", "waiting"):
            continue
        k += 1
        line = lines[(k - 1) % len(lines)]
        draw = rng.getstate()
        for extra in np.arange(0.0, 12.01, 0.5):
            rng.setstate(draw)
            ped = _pedestrian(rng, k, role, line, float(extra))
            if not _touches_any(ped, agents):
                agents.append(ped)
                break
    return agents


def _touches_any(agent: Agent, others) -> bool:
    """Whether ``agent`` comes within 0.15 m of any of ``others`` while both are there."""
    return _first_touched(agent, others) is not None


def _first_touched(agent: Agent, others) -> Agent | None:
    """The first of ``others`` that ``agent`` comes within 0.15 m of while both are there
    (checked every 0.5 s of the script), else None."""
    every = 5
    a, av = agent.boxes()[::every], agent.track[::every, 3] > 0.5
    for o in others:
        both = av & (o.track[::every, 3] > 0.5)
        if both.any() and boxes_overlap_pairs(a[both], o.boxes()[::every][both], 0.15).any():
            return o
    return None


def _column_lines() -> list[float]:
    ys = lot.COL_Y
    return [(ys[i] + ys[i + 1]) / 2 for i in range(len(ys) - 1)]


EGO_START_CLEAR = 2.45 + PEDESTRIAN_HALF[1] + 0.2  # m from the ego's start y: no crossing


def _crossing_lines(start_y: float, target_y: float, d: float) -> list[float]:
    """Column lines a pedestrian may cross on: from 6 m behind the ego's start to 12 m
    beyond its target, not the target's own two lines, and not a line through the ego's
    start box (within ``EGO_START_CLEAR`` of its y: that pedestrian walks into the car
    standing at its start, which can neither move during the start hold nor get out of his
    way by waiting)."""
    lo, hi = sorted((start_y - 6.0 * d, target_y + 12.0 * d))
    lines = [y for y in _column_lines() if lo <= y <= hi and abs(y - target_y) > 2.0
             and abs(y - start_y) > EGO_START_CLEAR]
    return lines or [min(_column_lines(), key=lambda y: abs(abs(y - target_y) - 4.6))]


def _pedestrian(rng: random.Random, k: int, role: str, line_y: float,
                extra_wait: float = 0.0) -> Agent:
    """Walks from one median across the aisle to the other along a column line; a waiting
    one stops 0.5 m short of the aisle for 1.5-4 s first (plus ``extra_wait``: for the
    cars)."""
    speed = rng.uniform(1.0, 1.5)
    from_row3 = rng.random() < 0.5
    x0, x1 = (lot.MEDIAN_34_X, lot.MEDIAN_12_X) if from_row3 else (lot.MEDIAN_12_X,
                                                                  lot.MEDIAN_34_X)
    edge = lot.AISLE_X_MIN - 0.5 if from_row3 else lot.AISLE_X_MAX + 0.5
    t_edge = rng.uniform(1.5, 9.0)  # when it reaches the aisle's edge
    wait = (rng.uniform(1.5, 4.0) if role == "waiting" else 0.0) + extra_wait
    colour = rng.choice(PEDESTRIAN_COLOURS)
    sign = 1.0 if x1 > x0 else -1.0
    yaw = 0.0 if sign > 0 else math.pi
    t = np.arange(0.0, SCRIPT_S + GRID_S / 2, GRID_S)
    to_edge = abs(edge - x0)
    # distance walked by time t: walk to the edge, wait, walk on to the far median
    t_start = t_edge - to_edge / speed
    walked = np.clip((t - t_start) * speed, 0.0, to_edge)
    after = np.clip((t - t_edge - wait) * speed, 0.0, abs(x1 - edge))
    x = x0 + sign * (walked + after)
    arrived = t_edge + wait + abs(x1 - edge) / speed
    visible = (t <= arrived + 1.0).astype(float)  # then it has gone between the rows
    track = np.column_stack([x, np.full_like(t, line_y), np.full_like(t, yaw), visible])
    return Agent(f"pedestrian {k}", PEDESTRIAN, role, PEDESTRIAN_HALF[0], PEDESTRIAN_HALF[1],
                 PEDESTRIAN_HEIGHT, colour, track=track)


def _leaving_car(rng: random.Random, spec, start_y: float, target, d: float,
                 delay: float = 0.0) -> Agent | None:
    """A parked car ahead of the ego (rows 2 and 3, not the target's neighbours) backs out
    into the aisle, turning to face the ego's way, and drives off the lot's end."""
    ahead = [c for c in spec.parked
             if lot.slot(c.slot).row in (2, 3) and (lot.slot(c.slot).y - start_y) * d > 8.0
             and abs(lot.slot(c.slot).y - target.y) > 2.5 * lot.SLOT_WIDTH]
    if not ahead:
        return None
    car = rng.choice(sorted(ahead, key=lambda c: c.slot))
    s = lot.slot(car.slot)
    m = car.car_model
    t0 = rng.uniform(0.5, 5.0) + delay
    speed = rng.uniform(2.0, 3.0)
    yaw0 = 0.0 if s.x > lot.AISLE_X else math.pi  # nose to the slot's back: it reverses out
    yaw1 = d * math.pi / 2
    turn = lot.wrap_angle(yaw1 - yaw0)
    straight = 1.0
    radius = abs(AISLE_CENTRE_X - s.x) - straight
    pts = [(s.x, s.y, yaw0)]
    x, y, yaw = s.x, s.y, yaw0
    step = 0.05
    for _ in range(int(straight / step)):  # reverse straight out
        x, y = x - math.cos(yaw) * step, y - math.sin(yaw) * step
        pts.append((x, y, yaw))
    n_arc = int(abs(turn) * radius / step)
    for _ in range(n_arc):  # reverse on the arc, turning to the ego's way
        yaw += math.copysign(step / radius, turn)
        x, y = x - math.cos(yaw) * step, y - math.sin(yaw) * step
        pts.append((x, y, yaw))
    reverse_len = len(pts)
    end_y = lot.LOT_Y_MAX + 3.0 if d > 0 else lot.LOT_Y_MIN - 3.0
    while (end_y - y) * d > 0:  # forwards along the aisle and out of the lot
        y += d * step
        pts.append((x, y, yaw))
    return Agent(f"car {s.id}", CAR, "leaving", m.length / 2, m.width / 2, m.height,
                 tuple(car.colour), model=car.model, replaces=s.id,
                 track=_timed(pts, t0, [1.0] * reverse_len + [speed] * (len(pts) - reverse_len)))


def _aisle_car(rng: random.Random, start_y: float, d: float) -> Agent | None:
    """A car in the aisle 9-14 m ahead of the ego that sets off its way at 2-3 m/s and
    leaves the lot; none where the ego starts too near the lot's end for one."""
    model = CAR_MODEL_BY_NAME[rng.choice(("sedan", "hatchback", "suv", "coupe"))]
    colour = rng.choice(CAR_COLOURS)
    gap = rng.uniform(9.0, 14.0)
    t0 = rng.uniform(0.0, 2.5)
    speed = rng.uniform(2.0, 3.0)
    y0 = start_y + d * gap
    room = (lot.LOT_Y_MAX - y0) if d > 0 else (y0 - lot.LOT_Y_MIN)
    if room < model.length / 2 + 1.0:
        return None
    end_y = lot.LOT_Y_MAX + 3.0 if d > 0 else lot.LOT_Y_MIN - 3.0
    ys = np.arange(0.0, abs(end_y - y0) + 0.05, 0.05)
    yaw = d * math.pi / 2
    pts = [(AISLE_CENTRE_X, y0 + d * s, yaw) for s in ys]
    return Agent("aisle car", CAR, "aisle", model.length / 2, model.width / 2, model.height,
                 tuple(colour), model=model.name, track=_timed(pts, t0, [speed] * len(pts)))


def _timed(pts, t0: float, speeds) -> np.ndarray:
    """Poses ``pts`` driven from ``t0`` at ``speeds`` (m/s per segment, 1 m/s^2 ramps at
    the start of each direction) -> the (K, 4) track on the grid, gone after the last."""
    pts = np.asarray(pts, dtype=float)
    seg = np.hypot(np.diff(pts[:, 0]), np.diff(pts[:, 1]))
    v = np.maximum(np.asarray(speeds[:-1], dtype=float), 0.3)
    # a gentle start: the first 1.5 m of each constant-speed run at half speed
    change = np.r_[True, np.abs(np.diff(v)) > 1e-9]
    run_start = np.maximum.accumulate(np.where(change, np.arange(len(v)), 0))
    along = np.cumsum(seg) - np.cumsum(seg)[run_start] + seg[run_start]
    v = np.where(along < 1.5, v * 0.5, v)
    arrive = t0 + np.r_[0.0, np.cumsum(seg / v)]
    t = np.arange(0.0, SCRIPT_S + GRID_S / 2, GRID_S)
    x = np.interp(t, arrive, pts[:, 0])
    y = np.interp(t, arrive, pts[:, 1])
    yaw = np.interp(t, arrive, np.unwrap(pts[:, 2]))
    visible = (t <= arrive[-1]).astype(float)
    return np.column_stack([x, y, yaw, visible])


def _static_boxes(spec) -> tuple[np.ndarray, list[str]]:
    """The scene's obstacle boxes (N, 5) and their names."""
    obs = obstacles(spec)
    return obstacle_boxes(obs), [o.name for o in obs]


def _clear(agents, statics: tuple, ego: np.ndarray) -> bool:
    """No agent touches another (0.3 m apart), a static box other than the car it replaces,
    or the ego's start box in the first 2 s."""
    return not _problem(agents, statics, ego)


def _problem(agents, statics: tuple, ego: np.ndarray) -> str:
    """What the first touch is ("" for none); checked every 0.5 s of the script."""
    every = 5
    boxes_s, names = statics
    early = int(2.0 / GRID_S / every) + 1
    for i, a in enumerate(agents):
        boxes, vis = a.boxes()[::every], a.track[::every, 3] > 0.5
        keep = [k for k, name in enumerate(names) if name != f"car {a.replaces}"]
        if boxes_overlap_many(boxes[vis, :3], a.half_length, a.half_width,
                              boxes_s[keep]).any():
            return f"{a.name} touches the scene"
        if boxes_overlap_many(boxes[:early, :3], a.half_length, a.half_width, ego).any():
            return f"{a.name} touches the ego's start"
        other = _first_touched(a, agents[i + 1:])
        if other is not None:
            return f"{a.name} touches {other.name}"
    return ""

