#!/usr/bin/python3
"""The detector benchmark side by side with scikit-learn, in one run.

    /usr/bin/python3 bench/compare_detectors.py [--repetitions 3]

Writes the datasets to build/bench_data if missing (the simulation's clean baseline, 50 episodes
x 200 steps x 3 drones x 2 senders = 60,000 comprehensive feature vectors, and synthetic Gaussian
mixtures of 60,000 x d for d = 8, 24, 48), runs build/bin/detector_bench (medians of the
repetitions) and bench/sklearn_reference.py on the same rows, and prints a markdown table with
the ratios.
"""
import argparse
import json
import os
import subprocess
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DATA = os.path.join(ROOT, "build", "bench_data")
BIN = os.path.join(ROOT, "build", "bin")
DATASETS = ["sim_comprehensive", "synthetic_d8", "synthetic_d24", "synthetic_d48"]


def make_data():
    os.makedirs(DATA, exist_ok=True)
    sim = os.path.join(DATA, "sim_comprehensive")
    if not os.path.exists(sim + ".csv"):
        policy = os.path.join(ROOT, "models", "policy_3drones.tifp")
        for suffix, episodes, seed in (("", 50, 400000), ("_queries", 2, 500000)):
            subprocess.run([os.path.join(BIN, "tif-sim"), "export-features", "--policy", policy,
                            f"--episodes={episodes}", f"--first_seed={seed}",
                            "--configurations=comprehensive", "--out", sim + suffix + ".csv"],
                           check=True, stdout=sys.stderr)
    rng = np.random.default_rng(7)
    for d in (8, 24, 48):
        path = os.path.join(DATA, f"synthetic_d{d}")
        if os.path.exists(path + ".csv"):
            continue
        centres = rng.normal(0, 4, (10, d))
        scales = rng.uniform(0.3, 1.5, (10, d))

        def sample(n):
            labels = rng.integers(0, 10, n)
            return centres[labels] + rng.normal(0, 1, (n, d)) * scales[labels]

        np.savetxt(path + ".csv", sample(60000), delimiter=",", fmt="%.10g")
        np.savetxt(path + "_queries.csv", sample(2400), delimiter=",", fmt="%.10g")


def run_cpp(repetitions):
    env = dict(os.environ, TIF_BENCH_DATA=DATA)
    result = subprocess.run(
        [os.path.join(BIN, "detector_bench"), "--benchmark_format=json",
         f"--benchmark_repetitions={repetitions}", "--benchmark_report_aggregates_only=true"],
        env=env, check=True, capture_output=True, text=True)
    rows = {}
    for b in json.loads(result.stdout)["benchmarks"]:
        if b.get("aggregate_name") != "median":
            continue
        name = b["run_name"].split("/")
        unit = {"ns": 1e-9, "us": 1e-6, "ms": 1e-3, "s": 1.0}[b["time_unit"]]
        key = (name[0], DATASETS[int(name[1])] if len(name) > 1 and name[1].isdigit() else "")
        rows[key] = {"seconds": b["real_time"] * unit, "memory_MB": b.get("memory_MB")}
    return rows


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--repetitions", type=int, default=3)
    args = parser.parse_args()
    make_data()
    print(f"running the C++ benchmarks ({args.repetitions} repetitions)...", file=sys.stderr)
    cpp = run_cpp(args.repetitions)
    print("running scikit-learn on the same data...", file=sys.stderr)
    sk = json.loads(subprocess.run(
        ["/usr/bin/python3", os.path.join(ROOT, "bench", "sklearn_reference.py"), DATA,
         ",".join(DATASETS), str(args.repetitions)], check=True, capture_output=True,
        text=True).stdout)

    def c(name, ds):
        return cpp[(name, ds)]["seconds"]

    print("| data | LOF fit (C++ / sklearn, ratio) | LOF single score (C++ / sklearn predict, ratio) "
          "| LOF batch 1,000 (C++ / sklearn, ratio) | k-d tree kNN / brute force, single | "
          "LOF memory | IF fit (C++ / sklearn) | IF single (C++ / sklearn) | AE fit | AE single |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for ds in DATASETS:
        s = sk[ds]
        print(f"| {ds} | {c('BM_LofFit', ds):.3f} s / {s['lof_fit_s']:.2f} s "
              f"({s['lof_algorithm']}), {s['lof_fit_s'] / c('BM_LofFit', ds):.0f}x "
              f"| {1e6 * c('BM_LofScoreSingle', ds):.1f} us / {s['lof_predict_single_us']:.0f} us, "
              f"{s['lof_predict_single_us'] / (1e6 * c('BM_LofScoreSingle', ds)):.0f}x "
              f"| {1e3 * c('BM_LofScoreBatch1000', ds):.1f} ms / "
              f"{1e3 * s['lof_score_batch1000_s']:.0f} ms, "
              f"{s['lof_score_batch1000_s'] / c('BM_LofScoreBatch1000', ds):.0f}x "
              f"| {1e6 * c('BM_KdTreeKnnSingle', ds):.1f} us / "
              f"{1e6 * c('BM_BruteForceKnnSingle', ds):.0f} us "
              f"| {cpp[('BM_LofFit', ds)]['memory_MB']:.1f} MB "
              f"| {c('BM_IsolationForestFit', ds):.3f} s / {s['iforest_fit_s']:.2f} s "
              f"| {1e6 * c('BM_IsolationForestScoreSingle', ds):.1f} us / "
              f"{s['iforest_predict_single_us']:.0f} us "
              f"| {c('BM_AutoencoderFit', ds):.1f} s "
              f"| {1e6 * c('BM_AutoencoderScoreSingle', ds):.2f} us |")
    fe = c("BM_FeatureExtractionPerMessage", "")
    print(f"\nfeature extraction (comprehensive, 3 drones): {1e6 * fe:.2f} us per frame of 2 "
          f"messages")


if __name__ == "__main__":
    main()
