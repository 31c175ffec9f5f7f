"""How the service's clean false alarms and its condition scale evolve along a flight: flies four
test flights of one member under one condition (clean, or with one compromise kind and process)
with the service in the loop, and prints the share of messages flagged and the mean condition
scale the receivers reported, per twentieth of the flight.

usage: condition_trace.py SERVER MEMBER CONDITION [KIND PROCESS]
  e.g. foreign/condition_trace.py build/bin/tif-server consensus2d noise3x
       foreign/condition_trace.py build/bin/tif-server consensus2d nominal noise bursts
"""
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(HERE, "..", "build", "python"))
import numpy as np  # noqa: E402

import run_family as rf  # noqa: E402
from tif_trust import TrustClient  # noqa: E402
from tiffamily import tif_arm  # noqa: E402
from tiffamily.compromise import Compromise  # noqa: E402
from tiffamily.conditions import Condition  # noqa: E402
from tiffamily.members import fly, rng_for  # noqa: E402
from tiffamily.server import ServerProcess  # noqa: E402

FLIGHTS = 4
BUCKETS = 20


class ScaleRecordingArm(tif_arm.TifArm):
    """The TIF arm that also keeps each step's condition scales (complete frames only)."""

    def begin(self, member, world, steps):
        super().begin(member, world, steps)
        self.scales = []

    def _stream_step(self, t, inbox, present):
        result = self.stream.step(inbox)
        self.scales.append(result.condition_scale.mean())
        return result.values, present, ~result.trusted


def main() -> int:
    server_bin, member, condition = sys.argv[1:4]
    kind, process = (sys.argv[4:6] if len(sys.argv) > 5 else (None, None))

    class Args:
        baseline = 100

    server = ServerProcess(server_bin)
    try:
        with TrustClient(server.address, timeout=60) as client:
            run = rf.MemberRun(rf.MEMBERS[member], Args(), client, server.address)
            run.prepare()
            m, cond = run.m, Condition.named(condition)
            arm = ScaleRecordingArm(client, run.swarm, server.address)
            flagged, total, scale = np.zeros(BUCKETS), np.zeros(BUCKETS), np.zeros(BUCKETS)
            for k in range(FLIGHTS):
                seed = rf.TEST_SEEDS + k
                attack = None
                if kind:
                    rng = rng_for(m.key, 3, rf.key(cond.name), rf.key(kind), rf.key(process), seed)
                    attack = Compromise(kind, process, m.layout, m.n, m.steps, m.dt, rng)
                f = fly(m, seed, arm, attack, cond)
                steps = f.flags.shape[0]
                for t in range(steps):
                    b = t * BUCKETS // steps
                    flagged[b] += (f.flags[t] & f.counted[t]).sum()
                    total[b] += f.counted[t].sum()
                    scale[b] += arm.scales[t] * BUCKETS / steps / FLIGHTS
            half = BUCKETS // 2
            print(f"{member} {condition} {kind or 'clean'}: flagged per twentieth of the flight, %:",
                  " ".join(f"{100 * a / b:.1f}" for a, b in zip(flagged, total)))
            print("mean condition scale:", " ".join(f"{x:.2f}" for x in scale))
            print(f"over the flight {100 * flagged.sum() / total.sum():.2f}%, second half "
                  f"{100 * flagged[half:].sum() / total[half:].sum():.2f}%")
            run.close()
    finally:
        server.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
