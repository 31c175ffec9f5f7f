"""The mission's reference path: where the formation's centre should be at every step.

Every drone knows the mission plan (the virtual leader), so each can compute its own slot and
the slot's velocity (the controllers' feed-forward). The path turns: its heading rate is a
sinusoid with a random period and phase plus a small steady turn, so the formation must follow
curves in both directions; 3D paths also climb and descend. Paths are drawn per seed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass
class ReferencePath:
    """Positions and velocities of the path's centre at steps 0..steps (inclusive)."""
    pos: np.ndarray   # (steps + 1, dims)
    vel: np.ndarray   # (steps + 1, dims)

    @staticmethod
    def draw(rng: np.random.Generator, dims: int, speed: float, turn_rate: float, dt: float,
             steps: int, substeps: int = 10) -> "ReferencePath":
        """A path at ground speed `speed` (m/s) whose heading rate swings up to `turn_rate`
        (rad/s) either way. Integrated on a finer grid than the simulation so that the path
        itself is smooth whatever the member's dt."""
        period = rng.uniform(10.0, 25.0)
        phase = rng.uniform(0, 2 * math.pi)
        bias = rng.uniform(-0.2, 0.2) * turn_rate
        heading0 = rng.uniform(-math.pi, math.pi)
        h = dt / substeps
        tt = np.arange((steps + 1) * substeps) * h
        rate = turn_rate * np.sin(2 * math.pi * tt / period + phase) + bias
        heading = heading0 + np.cumsum(rate) * h
        vxy = speed * np.stack([np.cos(heading), np.sin(heading)], axis=1)
        vel = vxy
        if dims == 3:
            amp = rng.uniform(0.5, 2.0)
            omega = 2 * math.pi / rng.uniform(8.0, 20.0)
            zphase = rng.uniform(0, 2 * math.pi)
            vz = amp * omega * np.cos(omega * tt + zphase)
            vel = np.concatenate([vxy, vz[:, None]], axis=1)
        pos = np.concatenate([np.zeros((1, dims)), np.cumsum(vel[:-1], axis=0) * h])
        start = rng.uniform(-20, 20, dims)
        if dims == 3:
            start[2] = rng.uniform(10, 30)  # flying altitude
        pos = pos + start
        return ReferencePath(pos[::substeps].copy(), vel[::substeps].copy())
