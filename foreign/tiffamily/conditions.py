"""Test conditions: how a test flight may differ from the nominal flights the detectors were
fitted on. The detector is always fitted on the member's nominal baseline; a condition is what
the world does to the fleet afterwards, which a user cannot refit for every time.

    nominal       held-out seeds, nothing changed
    noise3x       sensor noise three times the nominal
    fast          speed x1.5 on paths that turn 1.5 times harder
    wind          a steady 0.5 m/s wind (random horizontal direction) the controllers fight
    drops_indep   10% of messages lost, independently: the frame lacks that sender's message
    drops_bursts  10% lost in bursts of mean 5 steps
    leave         one drone leaves mid-flight (it stops sending and receiving)
    join          one drone joins late (it is nowhere before)
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tiffamily.compromise import markov_bursts

CONDITIONS = ("nominal", "noise3x", "fast", "wind", "drops_indep", "drops_bursts", "leave",
              "join")
DROP_SHARE = 0.1


@dataclass(frozen=True)
class Condition:
    name: str
    sensor_scale: float = 1.0
    speed_scale: float = 1.0
    turn_scale: float = 1.0
    wind: float = 0.0
    drops: str = ""          # "", "independent", "bursts"
    membership: str = ""     # "", "leave", "join"

    @staticmethod
    def named(name: str) -> "Condition":
        return {
            "nominal": Condition("nominal"),
            "noise3x": Condition("noise3x", sensor_scale=3.0),
            "fast": Condition("fast", speed_scale=1.5, turn_scale=1.5),
            "wind": Condition("wind", wind=0.5),
            "drops_indep": Condition("drops_indep", drops="independent"),
            "drops_bursts": Condition("drops_bursts", drops="bursts"),
            "leave": Condition("leave", membership="leave"),
            "join": Condition("join", membership="join"),
        }[name]

    def presence(self, rng: np.random.Generator, steps: int, n: int) -> "tuple[np.ndarray, np.ndarray]":
        """(messages (steps, n, n): whether i receives j's message at t; agents (steps, n):
        whether drone i is in the swarm at t). The diagonal is the drone's own state, present
        whenever the drone is."""
        messages = np.ones((steps, n, n), dtype=bool)
        agents = np.ones((steps, n), dtype=bool)
        if self.drops == "independent":
            messages &= rng.random((steps, n, n)) >= DROP_SHARE
        elif self.drops == "bursts":
            messages &= ~markov_bursts(rng, (n, n), steps, share=DROP_SHARE)
        if self.membership == "leave":
            who, when = int(rng.integers(n)), int(rng.integers(steps // 3, 2 * steps // 3))
            agents[when:, who] = False
        elif self.membership == "join":
            who, when = int(rng.integers(n)), int(rng.integers(steps // 4, steps // 2))
            agents[:when, who] = False
        messages &= agents[:, :, None] & agents[:, None, :]
        messages[:, np.arange(n), np.arange(n)] = agents
        return messages, agents
