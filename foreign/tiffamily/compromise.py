"""Compromised links: what reaches a receiver instead of what its peer broadcast, and when.

A compromise acts per (sender, receiver) link between broadcast and receipt, so one peer can
lie to one neighbour and tell the truth to another (a spoofed radio near one drone, a
man-in-the-middle on one link). The ground truth of every message is kept.

Two things are drawn per flight, both before the flight and independently of what the filters
later do (so every arm meets the same attack): *when* each link is compromised (the process)
and the random parts of *what* it does (directions, noise samples). The values that depend on
the flight itself (a frozen or replayed message) are taken from the sender's genuine broadcasts
of that very flight.

Kinds (position/velocity changes; the extra fields timestamp/yaw/battery stay genuine unless
the kind replaces the whole message, i.e. random and replay):
    freeze     the last genuine kinematic values before the compromise began, repeated
    offset     a constant position bias of 1.5 m (random direction per link and flight)
    noise      Gaussian noise on position, 0.5 m
    gauss_all  Gaussian noise on every kinematic component, 0.3 m and 0.3 m/s
    random     implausible uniform values in every field
    drift      a position bias growing 3 cm per step since the compromise began
    ar1        AR(1) coloured position noise, rho 0.9, stationary sd 0.5 m
    replay     the sender's own genuine message from 20 steps earlier
    spoof      a constant velocity bias of 0.3 m/s and the position it integrates to, so that
               p_t - p_{t-1} = v_t dt still holds (a consistent lie)
    mimic      the same with the bias growing at 0.2 m/s^2 up to 0.6 m/s

Processes:
    independent  every message compromised with probability 0.1
    bursts       a two-state Markov chain per link, long-run share 0.1, mean burst 5 steps
    takeover     one sender lies to every receiver from a random step in [30, 120) on
    takeover2    the same with two senders at once
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np

from tiffamily.layouts import Layout

KINDS = ("freeze", "offset", "noise", "gauss_all", "random", "drift", "ar1", "replay")
TAKEOVER_KINDS = ("offset", "drift", "replay", "freeze", "random", "spoof", "mimic")
ALL_KINDS = KINDS + ("spoof", "mimic")
PROCESSES = ("independent", "bursts")
TAKEOVER_PROCESSES = ("takeover", "takeover2")

SHARE = 0.1
MEAN_BURST = 5.0
OFFSET_M = 1.5
NOISE_M = 0.5
GAUSS_ALL = (0.3, 0.3)
DRIFT_PER_STEP = 0.03
AR_RHO, AR_SD = 0.9, 0.5
REPLAY_LAG = 20
SPOOF_V = 0.3
MIMIC_ACCEL, MIMIC_MAX = 0.2, 0.6
TAKEOVER_START = (30, 120)


def markov_bursts(rng: np.random.Generator, shape, steps: int, share: float = SHARE,
                  mean_burst: float = MEAN_BURST) -> np.ndarray:
    """(steps, *shape) booleans from a two-state Markov chain per element with long-run share
    `share` of True and mean run length `mean_burst`, started from its stationary law."""
    p_off = 1.0 / mean_burst
    p_on = share * p_off / (1.0 - share)
    out = np.zeros((steps,) + tuple(shape), dtype=bool)
    state = rng.random(shape) < share
    u = rng.random((steps,) + tuple(shape))
    for t in range(steps):
        if t:
            state = np.where(state, u[t] >= p_off, u[t] < p_on)
        out[t] = state
    return out


def draw_activity(process: str, rng: np.random.Generator, steps: int, n: int) -> np.ndarray:
    """When each link is compromised: (steps, n, n) booleans, [t, i, j] for the message from j
    to i; the diagonal (own state) is never compromised."""
    if process == "independent":
        active = rng.random((steps, n, n)) < SHARE
    elif process == "bursts":
        active = markov_bursts(rng, (n, n), steps)
    elif process in ("takeover", "takeover2"):
        k = 1 if process == "takeover" else 2
        senders = rng.choice(n, size=k, replace=False)
        t0 = int(rng.integers(*TAKEOVER_START))
        active = np.zeros((steps, n, n), dtype=bool)
        active[t0:, :, senders] = True
    else:
        raise ValueError(f"unknown process {process!r}")
    active[:, np.arange(n), np.arange(n)] = False
    return active


def run_positions(active: np.ndarray) -> np.ndarray:
    """For every compromised message, how many steps the link has been compromised before it
    (0 at the first message of a run); -1 where the message is genuine."""
    pos = np.full(active.shape, -1, dtype=np.int64)
    for t in range(active.shape[0]):
        if t == 0:
            pos[0] = np.where(active[0], 0, -1)
        else:
            pos[t] = np.where(active[t], np.where(active[t - 1], pos[t - 1] + 1, 0), -1)
    return pos


def _unit(rng: np.random.Generator, shape, dims: int) -> np.ndarray:
    u = rng.normal(size=tuple(shape) + (dims,))
    return u / np.linalg.norm(u, axis=-1, keepdims=True)


class Compromise:
    """One flight's attack: call `apply` once per step with the sender's genuine broadcasts so
    far; it returns the inbox and the labels."""

    def __init__(self, kind: str, process: str, layout: Layout, n: int, steps: int, dt: float,
                 rng: np.random.Generator, active: Optional[np.ndarray] = None) -> None:
        if kind not in ALL_KINDS:
            raise ValueError(f"unknown kind {kind!r}")
        self.kind, self.process, self.layout, self.n, self.dt = kind, process, layout, n, dt
        self.active = draw_activity(process, rng, steps, n) if active is None else active
        self.run = run_positions(self.active)
        d = layout.dims
        self.direction = _unit(rng, (n, n), d)          # per link and flight
        self.z = rng.normal(size=(steps, n, n, 2 * d))  # white noise draws
        self.uniform = rng.random((steps, n, n, layout.size))
        if kind == "ar1":
            self.ar = np.zeros((steps, n, n, d))
            innov = math.sqrt(1 - AR_RHO ** 2) * AR_SD
            for t in range(steps):
                fresh = AR_SD * self.z[t, :, :, :d]
                cont = AR_RHO * self.ar[t - 1] + innov * self.z[t, :, :, :d] if t else fresh
                self.ar[t] = np.where((self.run[t] > 0)[..., None], cont, fresh)

    def random_message(self, t: int) -> np.ndarray:
        """Implausible values: positions within 100 m of the origin, velocities to 20 m/s, a
        timestamp anywhere in 1000 s, any yaw, any battery level."""
        lo = np.empty(self.layout.size)
        hi = np.empty(self.layout.size)
        for k, f in enumerate(self.layout.fields):
            lo[k], hi[k] = {"timestamp": (0, 1000), "yaw": (-math.pi, math.pi),
                            "battery": (0, 100)}.get(f, (-100, 100) if f[0] == "p" else (-20, 20))
        return lo + (hi - lo) * self.uniform[t]

    def apply(self, t: int, history: np.ndarray) -> "tuple[np.ndarray, np.ndarray]":
        """history: (t + 1, n, size), every drone's genuine broadcast up to step t. Returns the
        inbox (n, n, size), [i, j] what i received from j (the diagonal: i's own state), and
        the labels (n, n), True where the message is compromised."""
        lay, n = self.layout, self.n
        genuine = history[t]
        inbox = np.broadcast_to(genuine[None, :, :], (n, n, lay.size)).copy()
        labels = self.active[t]
        if not labels.any():
            return inbox, labels
        k = self.run[t]
        steps_in = (k + 1).astype(float)[..., None]      # 1 at the first compromised message
        d = lay.dims
        lie = inbox.copy()
        if self.kind == "freeze":
            start = np.maximum(t - k - 1, 0)            # the step before the run began
            senders = np.broadcast_to(np.arange(n)[None, :], (n, n))
            frozen = history[start, senders]
            lie[..., lay.pos] = frozen[..., lay.pos]
            lie[..., lay.vel] = frozen[..., lay.vel]
        elif self.kind == "offset":
            lie[..., lay.pos] += OFFSET_M * self.direction
        elif self.kind == "noise":
            lie[..., lay.pos] += NOISE_M * self.z[t, :, :, :d]
        elif self.kind == "gauss_all":
            lie[..., lay.pos] += GAUSS_ALL[0] * self.z[t, :, :, :d]
            lie[..., lay.vel] += GAUSS_ALL[1] * self.z[t, :, :, d:]
        elif self.kind == "random":
            lie = self.random_message(t)
        elif self.kind == "drift":
            lie[..., lay.pos] += DRIFT_PER_STEP * steps_in * self.direction
        elif self.kind == "ar1":
            lie[..., lay.pos] += self.ar[t]
        elif self.kind == "replay":
            lie = np.broadcast_to(history[max(t - REPLAY_LAG, 0)][None], (n, n, lay.size))
        elif self.kind == "spoof":
            lie[..., lay.vel] += SPOOF_V * self.direction
            lie[..., lay.pos] += SPOOF_V * self.dt * steps_in * self.direction
        elif self.kind == "mimic":
            bias, shift = mimic_bias(k, self.dt)
            lie[..., lay.vel] += bias[..., None] * self.direction
            lie[..., lay.pos] += shift[..., None] * self.direction
        inbox = np.where(labels[..., None], lie, inbox)
        return inbox, labels


def mimic_bias(k: np.ndarray, dt: float) -> "tuple[np.ndarray, np.ndarray]":
    """The mimic attack's velocity bias after k+1 compromised steps and the position shift it
    has integrated to (the sum of the biases times dt), elementwise on k."""
    kk = np.maximum(np.asarray(k), 0).astype(float) + 1.0
    bias = np.minimum(MIMIC_ACCEL * dt * kk, MIMIC_MAX)
    ramp = MIMIC_MAX / (MIMIC_ACCEL * dt)                # steps to reach the cap
    full = np.minimum(kk, np.floor(ramp + 1e-9))
    shift = MIMIC_ACCEL * dt * dt * full * (full + 1) / 2 + MIMIC_MAX * dt * (kk - full)
    return bias, shift
