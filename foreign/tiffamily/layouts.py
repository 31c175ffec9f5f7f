"""Message layouts: where a member puts position, velocity and its extra fields.

The point of having several layouts is that a trust service used by outsiders must not assume
[x, y, vx, vy]. A layout maps kinematic state (and the extras some fleets broadcast: a
timestamp, a yaw angle, a battery level) to a flat message and back. Everything else in the
family handles messages only through a `Layout`, so the same attack, filter and metric code runs
on every member.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Tuple

import numpy as np

EXTRA_FIELDS = ("timestamp", "yaw", "battery")


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Wraps angles to (-pi, pi] (numpy's arctan2 can return -pi; we never do)."""
    w = np.mod(np.asarray(a, dtype=float) + math.pi, 2 * math.pi) - math.pi
    return np.where(w <= -math.pi, w + 2 * math.pi, w)


@dataclass(frozen=True)
class Layout:
    """A message layout: `fields` names every entry in order; "p0".."p2" are position
    components, "v0".."v2" velocity components, the rest extras from EXTRA_FIELDS."""
    fields: Tuple[str, ...]
    dims: int

    @staticmethod
    def kinematic_first(dims: int) -> "Layout":
        """The common [x, y(, z), vx, vy(, vz)] layout."""
        return Layout(tuple(f"p{k}" for k in range(dims)) + tuple(f"v{k}" for k in range(dims)),
                      dims)

    @staticmethod
    def telemetry(dims: int) -> "Layout":
        """A telemetry-style layout: [timestamp, velocity..., position..., yaw, battery]."""
        return Layout(("timestamp",) + tuple(f"v{k}" for k in range(dims)) +
                      tuple(f"p{k}" for k in range(dims)) + ("yaw", "battery"), dims)

    def __post_init__(self) -> None:
        for k in range(self.dims):
            pi, vi = self.fields.index(f"p{k}"), self.fields.index(f"v{k}")
            if pi != self.position_offset + k or vi != self.velocity_offset + k:
                raise ValueError("position and velocity components must each be contiguous")

    @property
    def size(self) -> int:
        return len(self.fields)

    @property
    def position_offset(self) -> int:
        return self.fields.index("p0")

    @property
    def velocity_offset(self) -> int:
        return self.fields.index("v0")

    @property
    def pos(self) -> slice:
        return slice(self.position_offset, self.position_offset + self.dims)

    @property
    def vel(self) -> slice:
        return slice(self.velocity_offset, self.velocity_offset + self.dims)

    def index(self, name: str) -> int:
        """The index of an extra field, or -1 when the layout has none."""
        return self.fields.index(name) if name in self.fields else -1

    @property
    def extra_indices(self) -> Tuple[int, ...]:
        return tuple(i for i, f in enumerate(self.fields) if f in EXTRA_FIELDS)

    def encode(self, pos: np.ndarray, vel: np.ndarray, t: float,
               yaw: np.ndarray, battery: np.ndarray) -> np.ndarray:
        """Messages (n, size) from per-agent position/velocity (n, dims), the time, yaw (n,)
        and battery (n,). Extras the layout lacks are dropped."""
        n = pos.shape[0]
        m = np.empty((n, self.size))
        m[:, self.pos] = pos
        m[:, self.vel] = vel
        for name, value in (("timestamp", np.full(n, t)), ("yaw", yaw), ("battery", battery)):
            k = self.index(name)
            if k >= 0:
                m[:, k] = value
        return m

    def detector_schema(self, dt: float) -> dict:
        """The keyword arguments of tif_trust.detector_spec for this layout (the schema only:
        everything else stays at the service's defaults)."""
        return dict(message_size=self.size, spatial_dims=self.dims,
                    position_offset=self.position_offset,
                    velocity_offset=self.velocity_offset, dt=dt)
