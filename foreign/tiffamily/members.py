"""The family's simulators ("members") and the closed loop that flies one of them.

Each member is a swarm with its own formation controller, disturbance model, sensor noise and
radio message layout. A flight step, for every drone at once:

  1. each drone estimates its own state (true state plus sensor noise: white, so a message's
     position change differs from its velocity times dt) and broadcasts it in its layout;
  2. an attacker (compromise.py, adaptive.py) may change what reaches each receiver; radio
     losses and membership changes (conditions.py) may remove messages;
  3. the arm (arms.py: no filter, oracle, Kalman gate, median gate, or the TIF service) decides
     what each drone is shown;
  4. each drone's controller turns its own estimate and what it is shown into a command, and
     the drone moves (with process noise, wind, actuator lag).

So what a filter shows changes the flight, which changes what is broadcast next (closed loop).
All random draws of a flight are made up front from its seed, so the arms of one scenario meet
the same world and the same attack.
"""
from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, field
from typing import Any, Dict, Optional

import numpy as np

from tiffamily import controllers as ctl
from tiffamily.conditions import Condition
from tiffamily.layouts import Layout, wrap_angle
from tiffamily.paths import ReferencePath

DEVELOPMENT, HELD_OUT = "development", "held-out"
WIND_TIME_S = 1.0   # acceleration members: wind (m/s) over this time is the push (m/s^2)


@dataclass(frozen=True)
class Member:
    """One simulator of the family."""
    name: str
    group: str
    n: int
    dims: int
    layout: Layout
    dt: float
    speed: float
    turn_rate: float          # rad/s, the path's largest heading rate
    sensor_pos: float         # m, sd
    sensor_vel: float         # m/s, sd
    controller: Any
    disturbance: str = "white"   # "white" velocity noise or "ou" (Ornstein-Uhlenbeck gusts)
    disturbance_sd: float = 0.1  # white: m/s per sqrt(s); ou: stationary m/s
    ou_time: float = 1.0
    action_noise: float = 0.0    # acceleration-command members: m/s^2 sd
    steps: int = 200
    spacing: float = 3.0
    lag: float = 0.3             # s, velocity-command actuator lag
    description: str = ""

    @property
    def key(self) -> int:
        return zlib.crc32(self.name.encode())

    def offsets(self) -> np.ndarray:
        """Formation offsets: a centred grid, alternate rows raised by 1 m in 3D."""
        cols = int(math.ceil(math.sqrt(self.n)))
        idx = np.arange(self.n)
        grid = np.stack([idx % cols, idx // cols], axis=1).astype(float) * self.spacing
        grid -= grid.mean(axis=0)
        if self.dims == 3:
            grid = np.concatenate([grid, np.where(idx % 2, 0.5, -0.5)[:, None]], axis=1)
        return grid


MEMBERS: Dict[str, Member] = {m.name: m for m in (
    Member("consensus2d", DEVELOPMENT, 5, 2, Layout.kinematic_first(2), 0.1, 1.0, 0.35,
           0.03, 0.05, ctl.Consensus(), "white", 0.1,
           description="consensus with feed-forward, white velocity noise"),
    Member("prop3d", DEVELOPMENT, 5, 3, Layout.kinematic_first(3), 0.05, 1.5, 0.35,
           0.05, 0.05, ctl.ProportionalToSlot(), "ou", 0.2,
           description="proportional-to-slot, Ornstein-Uhlenbeck gusts"),
    Member("layout2d", DEVELOPMENT, 8, 2, Layout.telemetry(2), 0.2, 2.5, 0.3,
           0.02, 0.02, ctl.Consensus(limit=7.0), "white", 0.1,
           description="telemetry layout [t, vx, vy, x, y, yaw, battery]"),
    Member("swarm20", HELD_OUT, 20, 2, Layout.kinematic_first(2), 0.1, 1.0, 0.35,
           0.1, 0.1, ctl.Consensus(), "white", 0.1,
           description="20 drones, noisy sensors"),
    Member("slow3", HELD_OUT, 3, 2, Layout.kinematic_first(2), 0.1, 0.5, 0.3,
           0.0, 0.0, ctl.ProportionalToSlot(), "white", 0.05,
           description="3 slow drones, perfect sensors"),
    Member("layout3d", HELD_OUT, 6, 3, Layout.telemetry(3), 0.1, 3.0, 0.8,
           0.05, 0.1, ctl.Consensus(limit=8.0), "white", 0.1,
           description="telemetry layout in 3D, fast on a strongly curving path"),
    Member("learned", HELD_OUT, 4, 2, Layout.kinematic_first(2), 0.1, 1.0, 0.35,
           0.02, 0.05, ctl.Learned(2), "white", 0.05, action_noise=0.1,
           description="an imitation-learned MLP policy, acceleration commands"),
)}
DEVELOPMENT_MEMBERS = tuple(m for m in MEMBERS if MEMBERS[m].group == DEVELOPMENT)
HELD_OUT_MEMBERS = tuple(m for m in MEMBERS if MEMBERS[m].group == HELD_OUT)


def rng_for(*keys: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(k) for k in keys]))


@dataclass
class World:
    """Everything random about one flight that is not the attack: the path, the starts, the
    noise samples, the wind, the radio losses and membership changes."""
    path: ReferencePath
    start: np.ndarray
    sensor: np.ndarray
    process: np.ndarray
    yaw: np.ndarray
    battery: np.ndarray
    drain: np.ndarray
    action: np.ndarray
    wind: np.ndarray
    messages: np.ndarray
    agents: np.ndarray

    @staticmethod
    def draw(member: Member, seed: int, condition: Condition, steps: int) -> "World":
        rng = rng_for(member.key, 1, seed)
        n, d = member.n, member.dims
        path = ReferencePath.draw(rng, d, member.speed * condition.speed_scale,
                                  member.turn_rate * condition.turn_scale, member.dt, steps)
        wind_dir = rng.uniform(0, 2 * math.pi)
        wind = np.zeros(d)
        wind[:2] = condition.wind * np.array([math.cos(wind_dir), math.sin(wind_dir)])
        world = World(path=path, start=rng.normal(size=(n, d)),
                      sensor=rng.normal(size=(steps, n, 2 * d)),
                      process=rng.normal(size=(steps, n, d)), yaw=rng.normal(size=(steps, n)),
                      battery=rng.normal(size=(steps, n)), drain=rng.uniform(0.02, 0.05, n),
                      action=rng.normal(size=(steps, n, d)), wind=wind,
                      messages=np.ones((steps, n, n), dtype=bool),
                      agents=np.ones((steps, n), dtype=bool))
        # the presence draws have their own stream so that a condition with losses does not
        # change the path or the noise of the same seed
        world.messages, world.agents = condition.presence(
            rng_for(member.key, 2, zlib.crc32(condition.name.encode()), seed), steps, n)
        return world


@dataclass
class Flight:
    """What one flight produced. Boolean arrays are (steps, n, n), [t, i, j] about the message
    from j to i; `counted` marks the messages that count in the detection metrics (peers'
    messages that arrived at a drone in the swarm)."""
    formation_error: float
    error_per_step: np.ndarray
    labels: np.ndarray
    flags: np.ndarray
    counted: np.ndarray
    history: Optional[np.ndarray] = None      # (steps, n, size) genuine broadcasts
    extra: Dict[str, Any] = field(default_factory=dict)

    def counts(self) -> Dict[str, int]:
        c, lab, fl = self.counted, self.labels, self.flags
        return dict(tp=int((c & lab & fl).sum()), fp=int((c & ~lab & fl).sum()),
                    fn=int((c & lab & ~fl).sum()), tn=int((c & ~lab & ~fl).sum()))


def fly(member: Member, seed: int, arm: Any, attack: Any = None,
        condition: Condition = Condition("nominal"), steps: Optional[int] = None,
        record: bool = False) -> Flight:
    """Flies one closed-loop flight. `arm` decides what the drones are shown (arms.py);
    `attack` is None (a clean flight), a compromise.Compromise, or an adaptive attacker (an
    object with `lie(t, inbox, labels, present, agents, history, arm)`)."""
    steps = steps or member.steps
    n, d, lay, dt = member.n, member.dims, member.layout, member.dt
    world = World.draw(member, seed, condition, steps)
    offsets = member.offsets()
    slot_p = world.path.pos[:, None, :] + offsets[None]        # (steps + 1, n, d)
    slot_v = np.broadcast_to(world.path.vel[:, None, :], slot_p.shape)
    p = slot_p[0] + 0.5 * world.start
    v = slot_v[0].copy()
    gust = np.zeros((n, d))
    sp, sv = member.sensor_pos * condition.sensor_scale, member.sensor_vel * condition.sensor_scale
    history = np.empty((steps, n, lay.size))
    labels_all = np.zeros((steps, n, n), dtype=bool)
    flags_all = np.zeros((steps, n, n), dtype=bool)
    err = np.zeros(steps)
    joined = world.agents[0].copy()
    arm.begin(member, world, steps)
    eye = np.eye(n, dtype=bool)
    for t in range(steps):
        active = world.agents[t]
        arriving = active & ~joined
        if arriving.any():   # a late joiner appears 1 m-ish off its slot, at the slot's speed
            p[arriving] = slot_p[t, arriving] + world.start[arriving]
            v[arriving] = slot_v[t, arriving]
            joined |= arriving
        meas_p = p + sp * world.sensor[t, :, :d]
        meas_v = v + sv * world.sensor[t, :, d:]
        yaw = wrap_angle(np.arctan2(v[:, 1], v[:, 0]) + 0.02 * world.yaw[t])
        battery = 100.0 - world.drain * t * dt + 0.05 * world.battery[t]
        history[t] = lay.encode(meas_p, meas_v, t * dt, yaw, battery)
        present = world.messages[t]
        if attack is None:
            inbox = np.broadcast_to(history[t][None], (n, n, lay.size)).copy()
            labels = np.zeros((n, n), dtype=bool)
        elif hasattr(attack, "apply"):
            inbox, labels = attack.apply(t, history[:t + 1])
        else:
            inbox = np.broadcast_to(history[t][None], (n, n, lay.size)).copy()
            inbox, labels = attack.lie(t, inbox, np.zeros((n, n), dtype=bool), present,
                                       active, history[:t + 1], arm)
        labels = labels & present & ~eye
        inbox = np.where(present[..., None], inbox, np.nan)
        shown, shown_present, flags = arm.step(t, inbox, present, labels, active)
        labels_all[t], flags_all[t] = labels, flags & present & ~eye
        usable = shown_present & present & active[None, :] & ~eye
        u = member.controller(meas_p, meas_v, shown[..., lay.pos], shown[..., lay.vel], usable,
                              slot_p[t], slot_v[t], offsets)
        err[t] = np.linalg.norm(p[active] - slot_p[t, active], axis=1).mean() \
            if active.any() else 0.0
        # the drone moves
        if member.disturbance == "ou":
            a = math.exp(-dt / member.ou_time)
            gust = a * gust + member.disturbance_sd * math.sqrt(1 - a * a) * world.process[t]
            kick = 0.0
        else:
            kick = member.disturbance_sd * math.sqrt(dt) * world.process[t]
        if member.controller.command == "velocity":
            v_new = v + (dt / member.lag) * (u + world.wind + gust - v) + kick
        else:
            # the wind pushes an acceleration-commanded drone as a steady force
            accel = u + member.action_noise * world.action[t] + world.wind / WIND_TIME_S
            v_new = v + accel * dt + kick
        p_new = p + v_new * dt
        frozen = ~active                         # gone, or not there yet: not simulated
        p = np.where(frozen[:, None], p, p_new)
        v = np.where(frozen[:, None], v, v_new)
    counted = world.messages & world.agents[:, :, None] & ~eye[None]
    flight = Flight(float(err.mean()), err, labels_all, flags_all, counted,
                    history if record else None)
    flight.extra.update(arm.flight_stats())
    if hasattr(attack, "flight_stats"):
        flight.extra.update(attack.flight_stats())
    return flight


def baseline_inboxes(history: np.ndarray) -> np.ndarray:
    """A clean flight's swarm steps (steps, n, n, size) from its broadcasts: everyone heard
    everyone's genuine message, and the diagonal is each drone's own state."""
    steps, n, size = history.shape
    return np.ascontiguousarray(np.broadcast_to(history[:, None], (steps, n, n, size)))
