"""Formation controllers: what each drone does with its own state and what it is shown.

All controllers take the same inputs, for all drones at once (so a flight step is a handful of
numpy operations, not a Python loop over drones):

    own_p, own_v      (n, d)     each drone's own state estimate (its own message),
    peer_p, peer_v    (n, n, d)  [i, j]: what drone i is shown about drone j,
    present           (n, n)     whether drone i has anything to use about j this step,
    slot_p, slot_v    (n, d)     each drone's slot on the mission plan and the slot's velocity,
    offsets           (n, d)     each drone's place in the formation.

A peer with nothing shown (its message dropped, the peer gone or not yet there, or withheld by
a filter with nothing to recover it from) is left out of the peer terms for that step: the peer
terms are averages over the peers present, so a drone that hears nobody flies its slot on the
plan alone. Peers matter on purpose: the peer terms pull each drone towards where its
neighbours say the formation is, so a lie a drone believes moves it (closed loop).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Tuple

import numpy as np


def _peer_means(own_p: np.ndarray, own_v: np.ndarray, peer_p: np.ndarray, peer_v: np.ndarray,
                present: np.ndarray, offsets: np.ndarray) -> Tuple[np.ndarray, np.ndarray,
                                                                    np.ndarray]:
    """(mean formation-corrected peer position minus own, mean peer velocity minus own,
    number of peers present), the peer terms of every controller here."""
    w = present.astype(float)
    np.fill_diagonal(w, 0.0)
    count = w.sum(axis=1)
    safe = np.maximum(count, 1.0)[:, None]
    centre_j = peer_p - offsets[None, :, :]                 # where j says the centre is
    centre_i = own_p - offsets                              # where i thinks it is
    dp = (w[:, :, None] * np.nan_to_num(centre_j)).sum(axis=1) / safe - centre_i
    dv = (w[:, :, None] * np.nan_to_num(peer_v)).sum(axis=1) / safe - own_v
    none = count == 0
    dp[none] = 0.0
    dv[none] = 0.0
    return dp, dv, count


def _clip_norm(u: np.ndarray, limit: float) -> np.ndarray:
    norm = np.linalg.norm(u, axis=1, keepdims=True)
    return u * np.minimum(1.0, limit / np.maximum(norm, 1e-12))


@dataclass(frozen=True)
class Consensus:
    """Consensus formation control with leader feed-forward: fly the slot's velocity, close on
    the slot, and agree with the peers on where the formation's centre is and how fast it
    moves. Returns velocity commands."""
    k_slot: float = 0.6
    k_peer: float = 0.8
    k_vel: float = 0.3
    limit: float = 5.0
    command = "velocity"

    def __call__(self, own_p, own_v, peer_p, peer_v, present, slot_p, slot_v, offsets):
        dp, dv, _ = _peer_means(own_p, own_v, peer_p, peer_v, present, offsets)
        u = slot_v + self.k_slot * (slot_p - own_p) + self.k_peer * dp + self.k_vel * dv
        return _clip_norm(u, self.limit)


@dataclass(frozen=True)
class ProportionalToSlot:
    """Proportional control to a slot that is half the mission plan's and half where the peers
    say the formation is (a drone that trusted only the plan would not need its radio).
    Returns velocity commands."""
    k: float = 1.0
    peer_weight: float = 0.5
    limit: float = 5.0
    command = "velocity"

    def __call__(self, own_p, own_v, peer_p, peer_v, present, slot_p, slot_v, offsets):
        dp, _, count = _peer_means(own_p, own_v, peer_p, peer_v, present, offsets)
        # the peers' idea of my slot: their centre plus my offset, i.e. own_p + dp
        w = np.where(count > 0, self.peer_weight, 0.0)[:, None]
        target = (1 - w) * slot_p + w * (own_p + dp)
        return _clip_norm(slot_v + self.k * (target - own_p), self.limit)


# --- the learned policy ---------------------------------------------------------------------

def _expert(x: np.ndarray, a_max: float) -> np.ndarray:
    """The PD expert the policy imitates: x = [slot error, slot-velocity error, peer term] per
    dimension block; a saturated PD law on them (saturation makes it worth learning)."""
    d = x.shape[1] // 3
    lin = 1.2 * x[:, :d] + 1.8 * x[:, d:2 * d] + 0.8 * x[:, 2 * d:]
    return a_max * np.tanh(lin / a_max)


class MLP:
    """A two-hidden-layer tanh network, fitted with Adam on mean squared error."""

    def __init__(self, sizes, rng: np.random.Generator) -> None:
        self.w = [rng.normal(0, 1 / np.sqrt(a), (a, b)) for a, b in zip(sizes[:-1], sizes[1:])]
        self.b = [np.zeros(b) for b in sizes[1:]]

    def forward(self, x: np.ndarray):
        hs = [x]
        for k, (w, b) in enumerate(zip(self.w, self.b)):
            z = hs[-1] @ w + b
            hs.append(np.tanh(z) if k < len(self.w) - 1 else z)
        return hs

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return self.forward(x)[-1]

    def fit(self, x: np.ndarray, y: np.ndarray, rng: np.random.Generator, iters: int = 3000,
            batch: int = 256, lr: float = 3e-3) -> float:
        params = self.w + self.b
        m = [np.zeros_like(p) for p in params]
        v = [np.zeros_like(p) for p in params]
        for it in range(1, iters + 1):
            idx = rng.integers(0, x.shape[0], batch)
            hs = self.forward(x[idx])
            g = 2 * (hs[-1] - y[idx]) / batch
            gw, gb = [], []
            for k in range(len(self.w) - 1, -1, -1):
                gw.insert(0, hs[k].T @ g)
                gb.insert(0, g.sum(axis=0))
                if k:
                    g = (g @ self.w[k].T) * (1 - hs[k] ** 2)
            for p, gp, mp, vp in zip(params, gw + gb, m, v):
                mp *= 0.9
                mp += 0.1 * gp
                vp *= 0.999
                vp += 0.001 * gp * gp
                p -= lr * (mp / (1 - 0.9 ** it)) / (np.sqrt(vp / (1 - 0.999 ** it)) + 1e-8)
        return float(np.mean((self(x) - y) ** 2))


@functools.lru_cache(maxsize=4)
def learned_policy(dims: int, a_max: float = 3.0, seed: int = 7) -> Tuple[MLP, float]:
    """The imitation-learned policy (trained once per process, deterministically: a fixed
    seed, random states around the formation) and its training mean squared error."""
    rng = np.random.default_rng(seed)
    n = 20000
    x = np.concatenate([rng.normal(0, 2.0, (n, dims)), rng.normal(0, 1.0, (n, dims)),
                        rng.normal(0, 1.5, (n, dims))], axis=1)
    y = _expert(x, a_max)
    net = MLP([3 * dims, 32, 32, dims], rng)
    mse = net.fit(x, y, rng)
    return net, mse


@dataclass(frozen=True)
class Learned:
    """A drone policy learned by imitation of a saturated PD expert on random states (it sees
    its slot error, its velocity error against the slot, and the peer consensus term) and
    returns acceleration commands. It is a black box to the trust filter like any policy."""
    dims: int = 2
    a_max: float = 3.0
    command = "acceleration"

    def __call__(self, own_p, own_v, peer_p, peer_v, present, slot_p, slot_v, offsets):
        net, _ = learned_policy(self.dims, self.a_max)
        dp, _, _ = _peer_means(own_p, own_v, peer_p, peer_v, present, offsets)
        x = np.concatenate([slot_p - own_p, slot_v - own_v, dp], axis=1)
        return _clip_norm(net(x), self.a_max)
