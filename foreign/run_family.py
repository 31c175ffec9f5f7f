#!/usr/bin/python3
"""Evaluates the TIF trust service on the foreign simulator family.

    run_family.py --out DIR [--members a,b] [--conditions c,d] [--flights 12] [--quick]
                  [--server build/bin/tif-server] [--python build/python] [--no-phase2]

Starts its own tif-server (loopback, a free port, a temporary data directory), and for every
member: flies clean baseline flights, fits the TIF detectors on them with `fit_swarm` and the
service's defaults (only the message layout set), calibrates the Kalman and median gates on the
same flights, then flies every scenario (condition x kind x process) with every arm on the same
seeds and the same attack draws. A progress line per scenario goes to stderr; DIR/report.md and
DIR/results.json (raw per-flight counts) are rewritten after every member.

Exits 1 if a harness sanity check fails (the oracle's F1 is not 1, the unfiltered arm flags
something, random values without a filter do not hurt the formation), which is what the
foreign_family_smoke test relies on.
"""
from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import sys
import time
import zlib
from typing import Dict, List

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
sys.path.insert(0, HERE)

import numpy as np  # noqa: E402

from tiffamily import report  # noqa: E402
from tiffamily.adaptive import AdaptiveAttacker  # noqa: E402
from tiffamily.arms import KalmanGate, MedianGate, NoFilter, Oracle  # noqa: E402
from tiffamily.compromise import (KINDS, PROCESSES, TAKEOVER_KINDS, Compromise)  # noqa: E402
from tiffamily.conditions import CONDITIONS, Condition  # noqa: E402
from tiffamily.members import MEMBERS, baseline_inboxes, fly, rng_for  # noqa: E402
from tiffamily.metrics import summarise  # noqa: E402

ARMS = ("none", "tif", "oracle", "kalman", "median")
ADAPTIVE_ARMS = ("none", "tif", "kalman")
CHANGED_KINDS = ("offset", "random")
BASELINE_SEEDS = 0
TEST_SEEDS = 100_000
ADAPTIVE_SEEDS = 200_000
MATERIAL_M = 0.01   # a formation-error difference worth naming (m)


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def key(text: str) -> int:
    return zlib.crc32(text.encode())


def scenarios_for(condition: str, kinds, processes) -> List[tuple]:
    if condition == "nominal":
        return [("clean", "-")] + [(k, p) for k in kinds for p in processes]
    return [("clean", "-")] + [(k, p) for k in kinds if k in CHANGED_KINDS for p in processes]


def flight_record(seed: int, flight) -> Dict:
    rec = dict(seed=seed, formation_error=round(flight.formation_error, 6), **flight.counts())
    for k, v in flight.extra.items():
        rec[k] = v
    return rec


class MemberRun:
    def __init__(self, member, args, client, address) -> None:
        self.m, self.args, self.client, self.address = member, args, client, address
        self.swarm = f"foreign-{member.name}"
        self.out: Dict = dict(group=member.group, description=member.description,
                              spec=dict(n=member.n, dims=member.dims, dt=member.dt,
                                        steps=member.steps, speed=member.speed,
                                        layout=list(member.layout.fields),
                                        sensor_pos=member.sensor_pos,
                                        sensor_vel=member.sensor_vel),
                              conditions={})

    # --- fitting and calibration -----------------------------------------------------------

    def prepare(self) -> None:
        from tif_trust import detector_spec
        from tiffamily.tif_arm import TifArm
        m, args = self.m, self.args
        t0 = time.time()
        histories = [fly(m, BASELINE_SEEDS + s, NoFilter(), record=True).history
                     for s in range(args.baseline)]
        recordings = np.stack([baseline_inboxes(h) for h in histories])
        t1 = time.time()
        spec = detector_spec(**m.layout.detector_schema(m.dt))
        detectors = self.client.fit_swarm(self.swarm, list(recordings), spec)
        t2 = time.time()
        q, rates = KalmanGate.calibrate(m, recordings)
        thr, median_sweep = MedianGate.calibrate(m, recordings)
        t3 = time.time()
        self.out["fit"] = dict(baseline_flights=args.baseline, seconds=t2 - t1,
                               baseline_seconds=t1 - t0,
                               thresholds=[round(d.threshold, 3) for d in detectors],
                               baseline_vectors=[d.baseline_vectors for d in detectors],
                               senders_per_frame=sorted({d.senders_per_frame
                                                         for d in detectors}),
                               fitted_spec=str(detectors[0].spec).replace("\n", " "))
        self.out["calibration"] = dict(kalman_q=q, kalman_rate=rates[f"{q:.4g}"],
                                       kalman_sweep=rates, median_threshold=thr,
                                       median_sweep=median_sweep,
                                       seconds=t3 - t2)
        log(f"[{m.name}] baseline {t1 - t0:.1f} s, fit {t2 - t1:.1f} s, gates {t3 - t2:.1f} s "
            f"(kalman q {q:.3g}, median {thr:.3f} m)")
        self.arms = dict(none=NoFilter(), tif=TifArm(self.client, self.swarm, self.address),
                         oracle=Oracle(), kalman=KalmanGate(q), median=MedianGate(thr))

    # --- scenarios -----------------------------------------------------------------------------

    def scenario(self, condition: Condition, kind: str, process: str, flights: int,
                 arms=ARMS, steps=None) -> Dict:
        m = self.m
        steps = steps or m.steps
        res = dict(kind=kind, process=process, arms={})
        t0 = time.time()
        for arm_name in arms:
            arm = self.arms[arm_name]
            recs = []
            for k in range(flights):
                seed = TEST_SEEDS + k
                attack = None
                if kind != "clean":
                    rng = rng_for(m.key, 3, key(condition.name), key(kind), key(process), seed)
                    attack = Compromise(kind, process, m.layout, m.n, steps, m.dt, rng)
                recs.append(flight_record(seed, fly(m, seed, arm, attack, condition, steps)))
            res["arms"][arm_name] = dict(flights=recs, summary=summarise(recs))
        line = " | ".join(
            f"{a} F1 {report._f(s['f1'])} fa {report._pct(s['false_alarm_rate'])} "
            f"fe {report._f(s['formation_error'])}"
            for a, s in ((a, res["arms"][a]["summary"]) for a in arms))
        refused = res["arms"].get("tif", {}).get("summary", {}).get("refused_frames", 0)
        log(f"[{m.name}] {condition.name} {kind}/{process}: {line}"
            f"{f' | tif refused {refused}' if refused else ''} ({time.time() - t0:.1f} s)")
        return res

    def run(self, conditions, kinds, processes, phase2: bool) -> None:
        args = self.args
        for cname in conditions:
            cond = Condition.named(cname)
            block = dict(scenarios={})
            for kind, process in scenarios_for(cname, kinds, processes):
                block["scenarios"][f"{kind} · {process}"] = self.scenario(
                    cond, kind, process,
                    args.flights if cname == "nominal" else args.condition_flights)
            self.out["conditions"][cname] = block
        if phase2:
            cond = Condition("nominal")
            block = dict(scenarios={})
            procs = ["takeover"] + (["takeover2"] if self.m.n >= 10 else [])
            for kind in TAKEOVER_KINDS:
                for process in procs:
                    block["scenarios"][f"{kind} · {process}"] = self.scenario(
                        cond, kind, process, args.flights)
            self.out["conditions"]["takeover"] = block
            self.out["adaptive"] = self.adaptive(args.adaptive_flights)
        self.out["summary"] = member_summary(self.out)

    def adaptive(self, flights: int) -> Dict:
        m = self.m
        steps = max(m.steps, 120 + int(math.ceil(20.0 / m.dt)) + 1)
        out = {}
        t0 = time.time()
        for arm_name in ADAPTIVE_ARMS:
            arm = self.arms[arm_name]
            recs = []
            for k in range(flights):
                seed = ADAPTIVE_SEEDS + k
                attacker = AdaptiveAttacker(m, rng_for(m.key, 4, seed))
                recs.append(flight_record(seed, fly(m, seed, arm, attacker, steps=steps)))
            agg = dict(flights=recs, steps=steps,
                       formation_error=float(np.mean([r["formation_error"] for r in recs])),
                       rpc_errors=sum(r.get("rpc_errors", 0) for r in recs))
            for s in (5, 10, 20):
                vals = [r[f"lie_m_after_{s}s"] for r in recs if r[f"lie_m_after_{s}s"] is not None]
                agg[f"lie_{s}s"] = float(np.mean(vals)) if vals else None
            out[arm_name] = agg
        log(f"[{m.name}] adaptive: " + " | ".join(
            f"{a} lie@5/10/20s {report._f(v['lie_5s'])}/{report._f(v['lie_10s'])}/"
            f"{report._f(v['lie_20s'])} m fe {report._f(v['formation_error'])}"
            for a, v in out.items()) + f" ({time.time() - t0:.1f} s)")
        return out

    def close(self) -> None:
        for arm in getattr(self, "arms", {}).values():
            if hasattr(arm, "close"):
                arm.close()


# --- summaries -----------------------------------------------------------------------------------

def _pool(scen_list, arm):
    return summarise([f for s in scen_list for f in s["arms"][arm]["flights"]])


def member_summary(m: Dict) -> Dict:
    conds = m["conditions"]
    nominal = conds.get("nominal", {"scenarios": {}})["scenarios"]
    attacked = [s for s in nominal.values() if s["kind"] != "clean"]
    s: Dict = {}
    for proc in ("independent", "bursts"):
        group = [x for x in attacked if x["process"] == proc]
        s[f"tif_f1_{proc}"] = _pool(group, "tif")["f1"] if group else None
    take = [x for x in conds.get("takeover", {"scenarios": {}})["scenarios"].values()]
    s["tif_f1_takeover"] = _pool(take, "tif")["f1"] if take else None
    clean = nominal.get("clean · -")
    s["clean_fpr"] = {a: v["summary"]["false_alarm_rate"]
                      for a, v in clean["arms"].items()} if clean else {}
    s["tif_collateral"] = _pool(attacked, "tif")["false_alarm_rate"] if attacked else None
    n3 = conds.get("noise3x", {"scenarios": {}})["scenarios"].get("clean · -")
    s["tif_noise3x_fpr"] = n3["arms"]["tif"]["summary"]["false_alarm_rate"] if n3 else None
    worse, material, total, shares = [], [], 0, []
    for cname, cond in conds.items():
        for skey, sc in cond["scenarios"].items():
            a = sc["arms"]
            if "tif" not in a or "none" not in a:
                continue
            total += 1
            fe_t, fe_n = a["tif"]["summary"]["formation_error"], a["none"]["summary"]["formation_error"]
            if fe_t > fe_n:
                worse.append(f"{cname}:{skey}")
                if fe_t > fe_n + MATERIAL_M:
                    material.append(f"{cname}:{skey}")
            if "oracle" in a and sc["kind"] != "clean":
                gain = fe_n - a["oracle"]["summary"]["formation_error"]
                if gain > 0.005:
                    shares.append((fe_n - fe_t) / gain)
    s["worse_than_none"], s["worse_than_none_list"], s["scenarios"] = len(worse), worse, total
    s["worse_than_none_material"] = material
    s["oracle_share"] = float(np.mean(shares)) if shares else None
    s["oracle_share_median"] = float(np.median(shares)) if shares else None
    s["oracle_share_scenarios"] = len(shares)
    behind_fe, behind_f1 = [], []
    for skey, sc in nominal.items():
        if sc["kind"] == "clean" or "kalman" not in sc["arms"]:
            continue
        t, k = sc["arms"]["tif"]["summary"], sc["arms"]["kalman"]["summary"]
        if t["formation_error"] > k["formation_error"]:
            behind_fe.append(skey)
        if (t["f1"] or 0) < (k["f1"] or 0):
            behind_f1.append(skey)
    s["behind_kalman_fe"], s["behind_kalman_f1"] = behind_fe, behind_f1
    s["groups"] = len(attacked)
    s["refused"] = {}
    errors: Dict[str, int] = {}
    for cname, cond in conds.items():
        r = fr = 0
        for sc in cond["scenarios"].values():
            if "tif" in sc["arms"]:
                r += sc["arms"]["tif"]["summary"]["refused_frames"]
                fr += sc["arms"]["tif"]["summary"]["frames"]
                for f in sc["arms"]["tif"]["flights"]:
                    for text, c in f.get("error_texts", {}).items():
                        errors[text] = errors.get(text, 0) + c
        if r:
            s["refused"][cname] = (r, fr)
    s["error_texts"] = dict(sorted(errors.items(), key=lambda kv: -kv[1])[:4])
    return s


def sanity_checks(results: Dict) -> List[str]:
    """What must hold whatever the service does; a failure means the harness is wrong."""
    failures = []
    for name, m in results["members"].items():
        for cname, cond in m["conditions"].items():
            clean_none = cond["scenarios"].get("clean · -", {}).get("arms", {}).get("none")
            for skey, sc in cond["scenarios"].items():
                a = sc["arms"]
                if "none" in a and (a["none"]["summary"]["tp"] + a["none"]["summary"]["fp"]):
                    failures.append(f"{name} {cname} {skey}: the unfiltered arm flagged messages")
                if sc["kind"] != "clean" and "oracle" in a:
                    if a["oracle"]["summary"]["f1"] != 1.0:
                        failures.append(f"{name} {cname} {skey}: oracle F1 "
                                        f"{a['oracle']['summary']['f1']} != 1")
                if sc["kind"] == "clean":
                    for arm, v in a.items():
                        if v["summary"]["tp"] + v["summary"]["fn"]:
                            failures.append(f"{name} {cname}: a clean flight has compromised "
                                            f"messages ({arm})")
                if sc["kind"] == "random" and clean_none and "none" in a:
                    if not (a["none"]["summary"]["formation_error"] >
                            clean_none["summary"]["formation_error"] + 0.05):
                        failures.append(f"{name} {cname} {skey}: random values without a filter "
                                        "do not hurt the formation")
    return failures


def write(out_dir: str, results: Dict) -> None:
    os.makedirs(out_dir, exist_ok=True)
    tmp = os.path.join(out_dir, "results.json.tmp")
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(results, f, indent=1, sort_keys=False)
    os.replace(tmp, os.path.join(out_dir, "results.json"))
    with open(os.path.join(out_dir, "report.md"), "w", encoding="utf-8") as f:
        f.write(report.render(results))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", required=True)
    p.add_argument("--members", default=",".join(MEMBERS))
    p.add_argument("--conditions", default=",".join(CONDITIONS))
    p.add_argument("--kinds", default=",".join(KINDS))
    p.add_argument("--processes", default=",".join(PROCESSES))
    p.add_argument("--flights", type=int, default=12)
    p.add_argument("--condition_flights", type=int, default=6,
                   help="flights per scenario under the changed conditions (lean)")
    p.add_argument("--baseline", type=int, default=100, help="clean baseline flights to fit on")
    p.add_argument("--adaptive_flights", type=int, default=6)
    p.add_argument("--no-phase2", dest="phase2", action="store_false")
    p.add_argument("--quick", action="store_true",
                   help="a smoke run: consensus2d, nominal, offset and random, few flights")
    p.add_argument("--server", default=os.path.join(REPO, "build", "bin", "tif-server"))
    p.add_argument("--python", default=os.path.join(REPO, "build", "python"),
                   help="where the built tif_trust package is")
    p.add_argument("--render", action="store_true",
                   help="only rewrite DIR/report.md from DIR/results.json")
    args = p.parse_args(argv)
    if args.render:
        with open(os.path.join(args.out, "results.json"), encoding="utf-8") as f:
            results = json.load(f)
        for m in results["members"].values():
            if m.get("conditions"):
                m["summary"] = member_summary(m)
        write(args.out, results)
        return 0
    if args.quick:
        args.members, args.conditions, args.kinds = "consensus2d", "nominal", "offset,random"
        args.flights, args.condition_flights, args.baseline, args.phase2 = 2, 2, 20, False
    sys.path.insert(0, os.path.abspath(args.python))
    from tif_trust import TrustClient
    from tiffamily.server import ServerProcess

    members = [m for m in args.members.split(",") if m]
    for name in members:
        if name not in MEMBERS:
            p.error(f"unknown member {name!r} (have {', '.join(MEMBERS)})")
    conditions = [c for c in args.conditions.split(",") if c]
    kinds = [k for k in args.kinds.split(",") if k]
    processes = [x for x in args.processes.split(",") if x]
    start = time.time()
    results: Dict = dict(run=dict(server=os.path.abspath(args.server),
                                  date=datetime.datetime.now().isoformat(timespec="seconds"),
                                  flights=args.flights, baseline_flights=args.baseline,
                                  condition_flights=args.condition_flights,
                                  adaptive_flights=args.adaptive_flights,
                                  quick=args.quick, argv=sys.argv[1:], member_seconds={}),
                         members={})
    server = ServerProcess(args.server)
    log(f"tif-server on {server.address} (pid {server.process.pid})")
    try:
        with TrustClient(server.address, timeout=60) as client:
            for name in members:
                t0 = time.time()
                run = MemberRun(MEMBERS[name], args, client, server.address)
                try:
                    run.prepare()
                    run.run(conditions, kinds, processes, args.phase2)
                finally:
                    run.close()
                results["members"][name] = run.out
                results["run"]["member_seconds"][name] = round(time.time() - t0, 1)
                results["run"]["seconds"] = time.time() - start
                write(args.out, results)
    finally:
        server.close()
    failures = sanity_checks(results)
    results["checks"] = failures or ["all passed: oracle F1 1.0 on every attacked scenario, the "
                                     "unfiltered arm flags nothing, random values without a "
                                     "filter hurt the formation"]
    results["run"]["seconds"] = time.time() - start
    write(args.out, results)
    log(f"done in {time.time() - start:.1f} s: {os.path.join(args.out, 'report.md')}")
    for f in failures:
        log("SANITY CHECK FAILED: " + f)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
