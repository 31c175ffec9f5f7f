"""How loudly a spoof contradicts a genuine drone's closed-loop behaviour, per step: on clean
flights of one member (no filter), the velocity change of sender j is regressed on its offset
from its mean place relative to receiver i and on its velocity relative to i (the controller's
answer to its formation error), and the residual's spread is compared with the shift a spoof
of 0.3 m/s (and the position it integrates to) puts into that residual t seconds after onset.
A shift of a fraction of one spread per step is evidence a sequential test needs many steps to
accumulate; several spreads is caught within a step or two.

usage: closed_loop_signal.py MEMBER [FLIGHTS]
  e.g. /usr/bin/python3 foreign/closed_loop_signal.py prop3d 40
"""
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import numpy as np  # noqa: E402

from tiffamily.arms import NoFilter  # noqa: E402
from tiffamily.compromise import SPOOF_V  # noqa: E402
from tiffamily.members import MEMBERS, fly  # noqa: E402

SETTLE = 20  # steps left out at each flight's start, where drones converge to their slots


def pair_features(history, layout, i, j):
    p, v = history[:, :, layout.pos], history[:, :, layout.vel]
    return p[:-1, j] - p[:-1, i], v[:-1, j] - v[:-1, i], v[1:, j] - v[:-1, j]


def main() -> int:
    member = MEMBERS[sys.argv[1]]
    flights = int(sys.argv[2]) if len(sys.argv) > 2 else 40
    lay, d = member.layout, member.dims
    histories = [fly(member, 3000 + s, NoFilter(), record=True).history for s in range(flights)]
    i, j = 0, 1
    mean_rel = np.concatenate(
        [pair_features(h, lay, i, j)[0][SETTLE:] for h in histories]).mean(axis=0)
    xs, ys = [], []
    for h in histories:
        rel, vrel, dv = pair_features(h, lay, i, j)
        xs.append(np.hstack([rel - mean_rel, vrel, np.ones((len(dv), 1))])[SETTLE:])
        ys.append(dv[SETTLE:])
    x, y = np.vstack(xs), np.vstack(ys)
    gains, *_ = np.linalg.lstsq(x, y, rcond=None)
    residual = y - x @ gains
    spread = residual[:, 0].std()
    print(f"{member.name}: dt {member.dt} s, velocity change sd {y[:, 0].std():.4f} m/s, "
          f"residual sd {spread:.4f} m/s (offset gain {gains[0, 0]:.3f}, relative velocity gain "
          f"{gains[d, 0]:.3f} per step)")
    for t in (0.0, 0.5, 1.0, 2.0):
        lie = np.zeros(2 * d + 1)
        lie[0], lie[d] = SPOOF_V * t, SPOOF_V
        shift = abs(lie @ gains[:, 0])
        print(f"  spoof after {t:.1f} s: the residual shifts {shift:.4f} m/s, "
              f"{shift / spread:.2f} of its spread")
    r = residual[:, 0]
    print("  residual autocorrelation, lag 1 / 5 / 10: " + " / ".join(
        f"{np.corrcoef(r[:-k], r[k:])[0, 1]:.2f}" for k in (1, 5, 10)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
