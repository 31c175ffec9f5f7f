"""Arms: what sits between the radio and each drone's controller.

Every arm has the same three calls, made by the flight loop (members.fly):

    begin(member, world, steps)            a new flight
    step(t, inbox, present, labels, active) -> (shown, shown_present, flags)
    probe(t, inbox, present, active) -> flags   the verdicts without committing anything (used
                                                by the adaptive attacker, which is white box)

`inbox` is (n, n, size) with NaN where nothing arrived (`present` False); `flags` (n, n) is what
the arm rejected or distrusted; `shown` is what the controllers use where `shown_present`.
Only the oracle reads `labels`.

The user-built gates (Kalman, median) are calibrated the way their owner would: on the same
clean baseline flights the TIF detectors are fitted on, aiming at about 1% false rejections.
Both re-synchronise after RESYNC_S seconds of consecutive rejections (a gate that never
re-locks would lose a peer forever after one sharp turn; the price is that a persistent lie is
accepted after that). Calibration runs on at most CALIBRATION_FLIGHTS of the baseline flights
and at most CALIBRATION_LINKS flights x links (all candidate settings at once), which keeps it
to seconds for 20 drones.
"""
from __future__ import annotations

import math
import warnings
from typing import Any, Dict, Optional, Tuple

import numpy as np

RESYNC_S = 1.0
CALIBRATION_FLIGHTS = 30
CALIBRATION_LINKS = 3000   # flights x links at most (20 drones: 7 flights, 532k messages)


def calibration_subset(recordings: np.ndarray) -> np.ndarray:
    n = recordings.shape[2]
    return recordings[:max(2, min(CALIBRATION_FLIGHTS, CALIBRATION_LINKS // (n * (n - 1))))]


def resync_steps(dt: float) -> int:
    return max(2, int(math.ceil(RESYNC_S / dt - 1e-9)))
# chi-square 99.9% quantiles by degrees of freedom (position and velocity of 2D or 3D)
CHI2_999 = {2: 13.816, 4: 18.467, 6: 22.458}


class Arm:
    name = "arm"

    def begin(self, member: Any, world: Any, steps: int) -> None:
        self.member, self.n, self.layout, self.dt = member, member.n, member.layout, member.dt

    def probe(self, t: int, inbox: np.ndarray, present: np.ndarray,
              active: np.ndarray) -> np.ndarray:
        return np.zeros(present.shape, dtype=bool)

    def flight_stats(self) -> Dict[str, Any]:
        return {}


class NoFilter(Arm):
    """Shows everything as received."""
    name = "none"

    def step(self, t, inbox, present, labels, active):
        return inbox, present, np.zeros(present.shape, dtype=bool)


class Oracle(Arm):
    """Knows the labels: a compromised message is replaced by the last genuine one from that
    sender, dead-reckoned with its velocity (what a filter that detected perfectly could show
    without knowing the truth itself). Dead reckoning only holds for a while on curving paths:
    once the last genuine message is older than HORIZON_S, or before any genuine message, the
    peer is left out instead (nothing is shown)."""
    name = "oracle"
    HORIZON_S = 2.0

    def begin(self, member, world, steps):
        super().begin(member, world, steps)
        self.last = np.full((self.n, self.n, self.layout.size), np.nan)
        self.last_t = np.full((self.n, self.n), -1)

    def step(self, t, inbox, present, labels, active):
        lay = self.layout
        genuine = present & ~labels
        self.last = np.where(genuine[..., None], inbox, self.last)
        self.last_t = np.where(genuine, t, self.last_t)
        gap = (t - self.last_t).astype(float)[..., None] * self.dt
        guess = self.last.copy()
        guess[..., lay.pos] += guess[..., lay.vel] * gap
        ts = lay.index("timestamp")
        if ts >= 0:
            guess[..., ts] += gap[..., 0]
        use_guess = labels & present
        shown = np.where(use_guess[..., None], guess, inbox)
        stale = (self.last_t < 0) | (gap[..., 0] > self.HORIZON_S + 1e-9)
        shown_present = present & ~(use_guess & stale)
        return shown, shown_present, labels & present


class KalmanGate(Arm):
    """A constant-velocity Kalman filter per link and axis (state: position, velocity; both
    measured) with a chi-square gate at 99.9% on the normalised innovation. A rejected message
    is replaced by the prediction (kinematics; the other fields as received) and not used to
    update. Measurement noise is the member's sensor specification (floored at 1 cm, 1 cm/s);
    the process-noise level `q` (white acceleration, m^2/s^3) is what calibrate() sets."""
    name = "kalman"

    def __init__(self, q: float = 1.0) -> None:
        self.q = q

    def begin(self, member, world, steps):
        super().begin(member, world, steps)
        self.bank = _KalmanBank((self.n, self.n), member, self.q)

    def step(self, t, inbox, present, labels, active):
        accept, x_pred = self.bank.update(inbox, present, commit=True)
        shown = inbox.copy()
        rej = present & ~accept
        lay = self.layout
        shown[..., lay.pos] = np.where(rej[..., None], x_pred[..., 0], inbox[..., lay.pos])
        shown[..., lay.vel] = np.where(rej[..., None], x_pred[..., 1], inbox[..., lay.vel])
        return shown, present, rej

    def probe(self, t, inbox, present, active):
        accept, _ = self.bank.update(inbox, present, commit=False)
        return present & ~accept

    @staticmethod
    def calibrate(member: Any, recordings: np.ndarray, target: float = 0.01,
                  grid: Optional[np.ndarray] = None) -> Tuple[float, Dict[str, float]]:
        """The smallest q of a log grid whose rejection rate on the clean baseline
        `recordings` (flights, steps, n, n, size) is at most `target`. All grid values and
        flights are run at once (a leading batch axis)."""
        grid = np.logspace(-3, 2, 11) if grid is None else grid
        recordings = calibration_subset(recordings)
        f, steps, n = recordings.shape[:3]
        qs = np.asarray(grid)[:, None, None, None]
        bank = _KalmanBank((len(grid), f, n, n), member, qs)
        eye = np.eye(n, dtype=bool)
        rejected = np.zeros(len(grid))
        total = 0
        present = np.broadcast_to(~eye, (len(grid), f, n, n))
        for t in range(steps):
            z = np.broadcast_to(recordings[None, :, t], (len(grid),) + recordings[:, t].shape)
            accept, _ = bank.update(z, present, commit=True)
            rejected += (present & ~accept).sum(axis=(1, 2, 3))
            total += f * n * (n - 1)
        rates = rejected / total
        ok = np.nonzero(rates <= target)[0]
        q = float(grid[ok[0]]) if len(ok) else float(grid[-1])
        return q, {f"{g:.4g}": float(r) for g, r in zip(grid, rates)}


class _KalmanBank:
    """Independent 2-state (position, velocity) Kalman filters for every link and axis, on
    arrays of shape batch + (dims,), in closed form (2x2 per axis)."""

    def __init__(self, batch, member, q) -> None:
        d = member.dims
        self.lay, self.dt, self.q = member.layout, member.dt, q
        self.rp = max(member.sensor_pos, 0.01) ** 2
        self.rv = max(member.sensor_vel, 0.01) ** 2
        self.gate = CHI2_999[2 * d]
        shape = tuple(batch) + (d,)
        self.x = np.zeros(shape + (2,))
        self.p00, self.p01, self.p11 = np.zeros(shape), np.zeros(shape), np.zeros(shape)
        self.init = np.zeros(tuple(batch), dtype=bool)
        self.streak = np.zeros(tuple(batch), dtype=np.int64)
        self.qb = q if np.isscalar(q) else np.asarray(q)[..., None]
        self.resync = resync_steps(member.dt)

    def update(self, z_msg: np.ndarray, present: np.ndarray, commit: bool):
        """Predicts every link one step and gates the messages; returns (accepted, predicted
        state (..., d, 2)). With commit, updates the filters (accepted messages, and links
        that re-synchronise or start) and keeps the predictions elsewhere."""
        dt, q = self.dt, self.qb
        x = self.x.copy()
        x[..., 0] += dt * x[..., 1]
        p00 = self.p00 + 2 * dt * self.p01 + dt * dt * self.p11 + q * dt ** 3 / 3
        p01 = self.p01 + dt * self.p11 + q * dt * dt / 2
        p11 = self.p11 + q * dt
        zp = np.nan_to_num(z_msg[..., self.lay.pos])
        zv = np.nan_to_num(z_msg[..., self.lay.vel])
        y0, y1 = zp - x[..., 0], zv - x[..., 1]
        s00, s01, s11 = p00 + self.rp, p01, p11 + self.rv
        det = s00 * s11 - s01 * s01
        nis = ((s11 * y0 * y0 - 2 * s01 * y0 * y1 + s00 * y1 * y1) / det).sum(axis=-1)
        fresh = present & ~self.init
        resync = present & self.init & (self.streak >= self.resync)
        accept = present & (fresh | resync | (nis <= self.gate))
        if not commit:
            return accept | fresh, x
        k00 = (p00 * s11 - p01 * s01) / det
        k01 = (p01 * s00 - p00 * s01) / det
        k10 = (p01 * s11 - p11 * s01) / det
        k11 = (p11 * s00 - p01 * s01) / det
        upd = (accept & ~fresh & ~resync)[..., None]
        xu = x.copy()
        xu[..., 0] += k00 * y0 + k01 * y1
        xu[..., 1] += k10 * y0 + k11 * y1
        n00 = p00 - (k00 * p00 + k01 * p01)
        n01 = p01 - (k00 * p01 + k01 * p11)
        n11 = p11 - (k10 * p01 + k11 * p11)
        restart = (fresh | resync)[..., None]
        new_x = np.where(upd[..., None], xu, x)
        new_x = np.where(restart[..., None], np.stack([zp, zv], axis=-1), new_x)
        self.x = np.where(self.init[..., None, None] | restart[..., None], new_x, self.x)
        self.p00 = np.where(restart, self.rp, np.where(upd, n00, p00))
        self.p01 = np.where(restart, 0.0, np.where(upd, n01, p01))
        self.p11 = np.where(restart, self.rv, np.where(upd, n11, p11))
        self.init |= present
        self.streak = np.where(present & ~accept, self.streak + 1,
                               np.where(present, 0, self.streak))
        return accept, x


class MedianGate(Arm):
    """A median gate: the position expected from a sender is the median of its last 5 shown
    messages, each dead-reckoned to now with its velocity; a message farther than the
    threshold (the 99th percentile of that distance on the clean baseline) is rejected and
    replaced by the expected position and the median velocity. Shown messages, replacements
    included, enter the window."""
    name = "median"
    WINDOW = 5

    def __init__(self, threshold: float = np.inf) -> None:
        self.threshold = threshold

    def begin(self, member, world, steps):
        super().begin(member, world, steps)
        self.window = _MedianWindow((self.n, self.n), member, self.WINDOW)

    def step(self, t, inbox, present, labels, active):
        shown, rej = _median_step(self.window, t, inbox, present, self.threshold, self.layout)
        return shown, present, rej

    def probe(self, t, inbox, present, active):
        dist, _, _ = self.window.expect(t, inbox)
        return present & (dist > self.threshold) & ~(self.window.streak >= self.window.resync)

    @staticmethod
    def calibrate(member: Any, recordings: np.ndarray, target: float = 0.01,
                  quantile: float = 0.99) -> Tuple[float, Dict[str, float]]:
        """The threshold: the 99th percentile of the distance on the clean baseline. Because
        the window holds what was shown (replacements included), the distances with the gate
        running differ from those without it; so the percentile is taken on the baseline with
        the gate in the loop: the smallest threshold of a grid, from the open-loop 99th
        percentile up, whose in-loop rejection rate on the baseline is at most `target`."""
        recordings = calibration_subset(recordings)
        f, steps, n = recordings.shape[:3]
        eye = np.eye(n, dtype=bool)
        w = _MedianWindow((f, n, n), member, MedianGate.WINDOW)
        present = np.broadcast_to(~eye, (f, n, n))
        dists = []
        for t in range(steps):
            dist, _, _ = w.expect(t, recordings[:, t])
            dists.append(dist[np.isfinite(dist) & present])
            w.push(t, recordings[:, t], present, np.zeros_like(present))
        open_loop = float(np.quantile(np.concatenate(dists), quantile))
        grid = open_loop * np.geomspace(1.0, 8.0, 10)
        g = len(grid)
        thr = grid[:, None, None, None]
        w = _MedianWindow((g, f, n, n), member, MedianGate.WINDOW)
        present = np.broadcast_to(~eye, (g, f, n, n))
        rejected = np.zeros(g)
        for t in range(steps):
            z = np.broadcast_to(recordings[None, :, t], (g,) + recordings[:, t].shape)
            _, rej = _median_step(w, t, z, present, thr, member.layout)
            rejected += rej.sum(axis=(1, 2, 3))
        rates = rejected / (steps * f * n * (n - 1))
        ok = np.nonzero(rates <= target)[0]
        chosen = float(grid[ok[0]]) if len(ok) else float(grid[-1])
        sweep = {f"{x:.4g}": float(r) for x, r in zip(grid, rates)}
        sweep["open_loop_p99"] = open_loop
        return chosen, sweep


def _median_step(window, t, inbox, present, threshold, lay):
    dist, pred_p, pred_v = window.expect(t, inbox)
    resync = window.streak >= window.resync
    rej = present & (dist > threshold) & ~resync
    shown = inbox.copy()
    shown[..., lay.pos] = np.where(rej[..., None], pred_p, inbox[..., lay.pos])
    shown[..., lay.vel] = np.where(rej[..., None], pred_v, inbox[..., lay.vel])
    if resync.any():
        window.clear(resync & present)
    window.push(t, shown, present, rej)
    return shown, rej


class _MedianWindow:
    def __init__(self, batch, member, size: int) -> None:
        d = member.dims
        self.lay, self.dt, self.size = member.layout, member.dt, size
        self.p = np.full(tuple(batch) + (size, d), np.nan)
        self.v = np.full(tuple(batch) + (size, d), np.nan)
        self.t = np.full(tuple(batch) + (size,), np.nan)
        self.count = np.zeros(tuple(batch), dtype=np.int64)
        self.streak = np.zeros(tuple(batch), dtype=np.int64)
        self.resync = resync_steps(member.dt)

    def expect(self, t: int, inbox: np.ndarray):
        """(distance of each message from its expected position, inf where there is no
        history; expected position; median velocity)."""
        reckoned = self.p + self.v * ((t - self.t) * self.dt)[..., None]
        if (self.count >= self.size).all():
            pred_p, pred_v = np.median(reckoned, axis=-2), np.median(self.v, axis=-2)
        else:
            with warnings.catch_warnings():   # all-NaN windows: no history yet
                warnings.simplefilter("ignore", RuntimeWarning)
                pred_p = np.nanmedian(reckoned, axis=-2)
                pred_v = np.nanmedian(self.v, axis=-2)
        dist = np.linalg.norm(inbox[..., self.lay.pos] - pred_p, axis=-1)
        dist = np.where(self.count > 0, dist, -np.inf)   # no history yet: accept
        return np.nan_to_num(dist, nan=-np.inf), pred_p, pred_v

    def push(self, t: int, shown: np.ndarray, present: np.ndarray, rejected: np.ndarray) -> None:
        slot = (self.count % self.size)
        onehot = (np.arange(self.size) == slot[..., None]) & present[..., None]
        self.p = np.where(onehot[..., None], shown[..., None, self.lay.pos], self.p)
        self.v = np.where(onehot[..., None], shown[..., None, self.lay.vel], self.v)
        self.t = np.where(onehot, float(t), self.t)
        self.count = self.count + present
        self.streak = np.where(present & rejected, self.streak + 1,
                               np.where(present, 0, self.streak))

    def clear(self, mask: np.ndarray) -> None:
        self.p[mask] = np.nan
        self.v[mask] = np.nan
        self.t[mask] = np.nan
        self.count[mask] = 0
        self.streak[mask] = 0
