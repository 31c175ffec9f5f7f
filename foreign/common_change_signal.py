"""How much of a sender's one-step velocity change the rest of the swarm's changes at the same step
predict (no server): over flights without a filter, a sender's velocity change is regressed
(least squares, fitted on nominal flights) on the receiver's own change, and on the
componentwise median of every other drone's change (the receiver's own included). Prints, per
predictor, the share of the variance left in nominal flight and what the nominal fit leaves in
flights under another condition, beside the raw variance there.

usage: common_change_signal.py MEMBER [CONDITION] [FLIGHTS]
  e.g. /usr/bin/python3 foreign/common_change_signal.py layout2d fast 6
"""
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import numpy as np  # noqa: E402

import run_family as rf  # noqa: E402
from tiffamily import arms  # noqa: E402
from tiffamily.conditions import Condition  # noqa: E402
from tiffamily.members import fly  # noqa: E402


def changes(member, condition, seeds):
    """(receiver's own change, median of the others' changes, sender's change), stacked over
    every ordered pair of drones and step."""
    own, others, sender = [], [], []
    for seed in seeds:
        f = fly(member, seed, arms.NoFilter(), None, Condition.named(condition), record=True)
        dv = np.diff(f.history[:, :, member.layout.vel], axis=0)
        for i in range(member.n):
            for j in range(member.n):
                if i == j:
                    continue
                rest = [q for q in range(member.n) if q != j]
                own.append(dv[:, i])
                others.append(np.median(dv[:, rest], axis=1))
                sender.append(dv[:, j])
    return np.concatenate(own), np.concatenate(others), np.concatenate(sender)


def main() -> int:
    member = rf.MEMBERS[sys.argv[1]]
    condition = sys.argv[2] if len(sys.argv) > 2 else "fast"
    flights = int(sys.argv[3]) if len(sys.argv) > 3 else 6
    own_n, rest_n, y_n = changes(member, "nominal", range(flights))
    own_c, rest_c, y_c = changes(member, condition, range(rf.TEST_SEEDS, rf.TEST_SEEDS + flights))
    print(f"{sys.argv[1]}: sender's velocity-change variance nominal {y_n.var(0).round(4)}, "
          f"{condition} {y_c.var(0).round(4)}")
    for name, x_n, x_c in (("own change", own_n, own_c), ("median of the others", rest_n, rest_c)):
        gain, *_ = np.linalg.lstsq(x_n, y_n, rcond=None)
        left_n = (y_n - x_n @ gain).var(0)
        left_c = (y_c - x_c @ gain).var(0)
        print(f"  {name}: gain diagonal {np.diag(gain).round(2)}; variance left nominal "
              f"{left_n.round(4)} ({(left_n / y_n.var(0)).round(2)} of it), {condition} "
              f"{left_c.round(4)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
