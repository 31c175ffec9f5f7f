"""Detection and formation metrics from raw per-flight counts (the counts are what
results.json keeps; everything here can be recomputed from them)."""
from __future__ import annotations

from typing import Dict, Iterable, Optional


def ratio(a: float, b: float) -> Optional[float]:
    return a / b if b else None


def summarise(flights: Iterable[Dict]) -> Dict[str, Optional[float]]:
    """Aggregates flights of one (member, condition, kind, process, arm): message counts are
    summed over flights (micro-averages), the formation error is averaged over flights."""
    flights = list(flights)
    tp = sum(f["tp"] for f in flights)
    fp = sum(f["fp"] for f in flights)
    fn = sum(f["fn"] for f in flights)
    tn = sum(f["tn"] for f in flights)
    precision, recall = ratio(tp, tp + fp), ratio(tp, tp + fn)
    if precision is None or recall is None:
        f1 = None if tp + fn == 0 else 0.0
    else:
        f1 = ratio(2 * precision * recall, precision + recall) or 0.0
    return dict(
        flights=len(flights), tp=tp, fp=fp, fn=fn, tn=tn,
        precision=precision, recall=recall, f1=f1,
        # among genuine messages: the clean FPR in clean flights, the collateral rate in
        # attacked ones
        false_alarm_rate=ratio(fp, fp + tn),
        formation_error=ratio(sum(f["formation_error"] for f in flights), len(flights)),
        refused_frames=sum(f.get("refused_frames", 0) for f in flights),
        frames=sum(f.get("frames", 0) for f in flights),
        unscored_messages=sum(f.get("unscored_messages", 0) for f in flights),
        rpc_errors=sum(f.get("rpc_errors", 0) for f in flights),
    )
