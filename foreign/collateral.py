"""Where do the service's false alarms on genuine messages of attacked flights come from? Flies
one scenario of one member with the TIF arm and without a filter, and sorts every genuine
message the service flagged: within 10 steps after a compromised message on the same link (the
track was damaged), after a compromise of the sender's own inbox (its flight was disturbed), or
neither. Also the missed compromised messages by what preceded them.

usage: collateral.py SERVER MEMBER KIND PROCESS [flights] [condition]
  e.g. foreign/collateral.py build/bin/tif-server consensus2d offset independent 6 nominal
"""
import os
import sys
HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(HERE, "..", "build", "python"))
import numpy as np
import run_family as rf
from tiffamily.server import ServerProcess
from tiffamily.conditions import Condition
from tiffamily.members import fly, rng_for
from tiffamily.compromise import Compromise
from tif_trust import TrustClient

server_bin, member, kind, process = sys.argv[1:5]
flights = int(sys.argv[5]) if len(sys.argv) > 5 else 6
cond = Condition.named(sys.argv[6]) if len(sys.argv) > 6 else Condition("nominal")
class A: pass
args = A(); args.baseline = 100
srv = ServerProcess(server_bin)
try:
    with TrustClient(srv.address, timeout=60) as client:
        run = rf.MemberRun(rf.MEMBERS[member], args, client, srv.address)
        run.prepare()
        m = run.m
        lags = {}; miss = []
        tot = dict(fp=0, fp_after_link=0, fp_sender_inbox=0, gen=0, tp=0, fn=0, fe=[], fe_none=[])
        for k in range(flights):
            seed = rf.TEST_SEEDS + k
            res = {}
            for arm_name in ("tif", "none"):
                attack = None
                if kind != "clean":
                    rng = rng_for(m.key, 3, rf.key(cond.name), rf.key(kind), rf.key(process), seed)
                    attack = Compromise(kind, process, m.layout, m.n, m.steps, m.dt, rng)
                res[arm_name] = fly(m, seed, run.arms[arm_name], attack, cond)
            f = res["tif"]
            lab, fl, c = f.labels, f.flags, f.counted
            T, n, _ = lab.shape
            tot["fe"].append(f.formation_error); tot["fe_none"].append(res["none"].formation_error)
            for t in range(T):
                for i in range(n):
                    for j in range(n):
                        if not c[t, i, j] or lab[t, i, j]:
                            continue
                        tot["gen"] += 1
                        if not fl[t, i, j]:
                            continue
                        tot["fp"] += 1
                        lo = max(0, t - 10)
                        if lab[lo:t, i, j].any():
                            tot["fp_after_link"] += 1
                            last = max(q for q in range(lo, t) if lab[q, i, j])
                            key_ = (t - last, bool(fl[last, i, j]))
                            lags[key_] = lags.get(key_, 0) + 1
                        elif lab[lo:t, j, :].any():
                            tot["fp_sender_inbox"] += 1
            for t in range(T):
                for i in range(n):
                    for j in range(n):
                        if c[t, i, j] and lab[t, i, j] and not fl[t, i, j]:
                            prev = [q for q in range(max(0, t - 10), t) if lab[q, i, j]]
                            run_ = 0
                            while t - run_ - 1 >= 0 and fl[t - run_ - 1, i, j]:
                                run_ += 1
                            miss.append((t, t - prev[-1] if prev else 0, bool(fl[t-1, i, j]) if t else None, run_))
            tot["tp"] += int((c & lab & fl).sum()); tot["fn"] += int((c & lab & ~fl).sum())
        fp = tot["fp"]
        print(f"{member} {cond.name} {kind}/{process}: genuine {tot['gen']} flagged {fp} ({100*fp/max(1,tot['gen']):.2f}%); "
              f"after a compromise on the same link (10 steps) {tot['fp_after_link']}; sender's own inbox attacked {tot['fp_sender_inbox']}; "
              f"other {fp - tot['fp_after_link'] - tot['fp_sender_inbox']}; recall {tot['tp']/max(1,tot['tp']+tot['fn']):.3f}; "
              f"fe tif {np.mean(tot['fe']):.3f} none {np.mean(tot['fe_none']):.3f}")
        print(sorted(lags.items()))
        import collections
        print("missed: step<20", sum(1 for m_ in miss if m_[0] < 20), "of", len(miss))
        print("missed by lag since previous compromise on link:", sorted(collections.Counter(m_[1] for m_ in miss).items()))
        print("missed with the previous message flagged:", collections.Counter(m_[2] for m_ in miss))
        print("flagged run before a missed one:", sorted(collections.Counter(min(m_[3], 60) for m_ in miss).items()))
        run.close()
finally:
    srv.close()
