#!/usr/bin/python3
"""Times scikit-learn on the datasets that bench/detector_bench.cc uses, in the same run.

Prints JSON: {dataset: {"lof_fit_s", "lof_predict_single_us", "lof_score_batch1000_s",
"iforest_fit_s", "iforest_predict_single_us", "lof_algorithm"}}. Medians of repetitions.
"""
import json
import os
import sys
import time

import numpy as np
from sklearn.ensemble import IsolationForest
from sklearn.neighbors import LocalOutlierFactor
from sklearn.preprocessing import StandardScaler

DATA = sys.argv[1]
DATASETS = sys.argv[2].split(",")
REPEATS = int(sys.argv[3]) if len(sys.argv) > 3 else 3


def median_time(fn, repeats):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


out = {}
for name in DATASETS:
    fit = np.loadtxt(os.path.join(DATA, name + ".csv"), delimiter=",")
    queries = np.loadtxt(os.path.join(DATA, name + "_queries.csv"), delimiter=",")
    scaler = StandardScaler().fit(fit)
    z, q = scaler.transform(fit), scaler.transform(queries)
    r = {}
    lof = LocalOutlierFactor(n_neighbors=20, contamination=0.05, novelty=True)
    r["lof_fit_s"] = median_time(lambda: lof.fit(z), REPEATS)
    r["lof_algorithm"] = lof._fit_method
    singles = [q[i:i + 1] for i in range(200)]
    r["lof_predict_single_us"] = 1e6 * median_time(lambda: [lof.predict(s) for s in singles], 3) / 200
    r["lof_score_batch1000_s"] = median_time(lambda: lof.score_samples(q[:1000]), REPEATS)
    forest = IsolationForest(n_estimators=100, contamination=0.05, random_state=1)
    r["iforest_fit_s"] = median_time(lambda: forest.fit(z), REPEATS)
    r["iforest_predict_single_us"] = (
        1e6 * median_time(lambda: [forest.predict(s) for s in singles[:50]], 3) / 50)
    out[name] = r
    print(f"sklearn {name}: {r}", file=sys.stderr)
print(json.dumps(out))
