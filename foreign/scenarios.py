"""One member fitted once, then a list of scenarios flown with every arm named: TIF's recall,
precision and share of genuine messages flagged, and each arm's formation error; `adaptive` runs
the white-box adaptive attacker instead (the lie's distance from the truth after 5, 10 and 20 s).

usage: scenarios.py SERVER MEMBER FLIGHTS KIND/PROCESS/CONDITION[,...] [ARM,...] [FIELD=VALUE,...]
  FIELD=VALUE: DetectorSpec fields set on top of the service's defaults (e.g. placement_share=0)
  e.g. foreign/scenarios.py build/bin/tif-server consensus2d 6 \
         clean/independent/nominal,spoof/takeover/nominal,adaptive/x/nominal tif,none,kalman
"""
import os
import sys
import time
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
server_bin, member = sys.argv[1:3]
flights = int(sys.argv[3])
scen = [x.split("/") for x in sys.argv[4].split(",")]  # kind/process/condition
arms = sys.argv[5].split(",") if len(sys.argv) > 5 else ["tif", "none"]
if len(sys.argv) > 6:
    import tif_trust
    overrides = {k: float(v) for k, v in (f.split("=") for f in sys.argv[6].split(","))}
    plain = tif_trust.detector_spec
    tif_trust.detector_spec = lambda *a, **kw: plain(*a, **{**kw, **overrides})
class A: pass
args = A(); args.baseline = 100
srv = ServerProcess(server_bin)
try:
    with TrustClient(srv.address, timeout=120) as client:
        run = rf.MemberRun(rf.MEMBERS[member], args, client, srv.address); run.prepare(); m = run.m
        for kind, process, cname in scen:
            if kind == "adaptive":
                out = run.adaptive(flights)
                print(f"{member} adaptive: " + " | ".join(f"{a} lie 5/10/20 s {v['lie_5s']}/{v['lie_10s']}/{v['lie_20s']} fe {v['formation_error']:.3f}" for a, v in out.items()), flush=True)
                continue
            cond = Condition.named(cname) if cname != "nominal" else Condition("nominal")
            t0 = time.time(); out = {}
            for arm in arms:
                tp = fp = fn = gen = 0; fe = []
                for k in range(flights):
                    seed = rf.TEST_SEEDS + k; attack = None
                    if kind != "clean":
                        rng = rng_for(m.key, 3, rf.key(cond.name), rf.key(kind), rf.key(process), seed)
                        attack = Compromise(kind, process, m.layout, m.n, m.steps, m.dt, rng)
                    f = fly(m, seed, run.arms[arm], attack, cond)
                    c = f.counts(); tp += c["tp"]; fp += c["fp"]; fn += c["fn"]; gen += c["fp"] + c["tn"]; fe.append(f.formation_error)
                out[arm] = (tp, fp, fn, gen, float(np.mean(fe)))
            tp, fp, fn, gen, fe = out["tif"]
            rec = tp / max(1, tp + fn); prec = tp / max(1, tp + fp)
            extra = " ".join(f"{a} {out[a][4]:.3f}" for a in arms if a != "tif")
            print(f"{member} {cname} {kind}/{process}: recall {rec:.3f} precision {prec:.3f} genuine flagged {100*fp/max(1,gen):.2f}% | fe tif {fe:.3f} {extra} ({time.time()-t0:.0f} s)", flush=True)
        run.close()
finally:
    srv.close()
