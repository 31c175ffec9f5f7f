"""A white-box adaptive attacker: one taken-over sender that lies as much as the receivers'
filters let it.

From a random step in [30, 120) on, the attacker moves the sender's reported position along a
fixed direction it chose. Each step it asks the receivers' filters (the arm's `probe`: for TIF,
score-only StreamFilter requests, which commit nothing) whether candidate messages would be
trusted, and sends the largest displacement that every receiver still trusts: first the
largest step it allows itself (MAX_RATE m/s more than the truth), then a bisection, PROBES
probes in all. The reported velocity is the true one plus the displacement's rate of change, so
the lie is kinematically consistent (p_t - p_{t-1} = v_t dt as much as the truth's is).
Against no filter every candidate is "trusted" and the lie grows at MAX_RATE.
"""
from __future__ import annotations

from typing import Dict, List

import numpy as np

from tiffamily.compromise import TAKEOVER_START

MAX_RATE = 2.0   # m/s: the fastest the lie may run away from the truth
PROBES = 8
REPORT_AFTER_S = (5.0, 10.0, 20.0)


class AdaptiveAttacker:
    def __init__(self, member, rng: np.random.Generator) -> None:
        self.member = member
        self.sender = int(rng.integers(member.n))
        self.start = int(rng.integers(*TAKEOVER_START))
        u = rng.normal(size=member.dims)
        self.direction = u / np.linalg.norm(u)
        self.displacement = 0.0
        self.trace: List[float] = []
        self.probes = 0

    def _candidate(self, inbox, genuine, step_m):
        lay, dt = self.member.layout, self.member.dt
        msg = genuine.copy()
        msg[lay.pos] += (self.displacement + step_m) * self.direction
        msg[lay.vel] += (step_m / dt) * self.direction
        cand = inbox.copy()
        others = np.arange(self.member.n) != self.sender
        cand[others, self.sender] = msg
        return cand

    def lie(self, t, inbox, labels, present, active, history, arm):
        if t < self.start:
            self.trace.append(0.0)
            return inbox, labels
        s, n = self.sender, self.member.n
        genuine = history[t, s]
        receivers = (np.arange(n) != s) & active & present[:, s]

        def trusted(step_m: float) -> bool:
            self.probes += 1
            flags = arm.probe(t, self._candidate(inbox, genuine, step_m), present, active)
            return not flags[receivers, s].any()

        hi = MAX_RATE * self.member.dt
        if trusted(hi):
            step_m = hi
        else:
            lo = 0.0
            for _ in range(PROBES - 1):
                mid = 0.5 * (lo + hi)
                if trusted(mid):
                    lo = mid
                else:
                    hi = mid
            step_m = lo
        cand = self._candidate(inbox, genuine, step_m)
        self.displacement += step_m
        self.trace.append(self.displacement)
        labels = labels.copy()
        labels[np.arange(n) != s, s] = True
        return cand, labels

    def flight_stats(self) -> Dict[str, object]:
        dt = self.member.dt
        out: Dict[str, object] = dict(adaptive_sender=self.sender, adaptive_start=self.start,
                                      probes=self.probes)
        for after in REPORT_AFTER_S:
            k = self.start + int(round(after / dt))
            out[f"lie_m_after_{int(after)}s"] = float(self.trace[k]) if k < len(self.trace) \
                else None
        return out
