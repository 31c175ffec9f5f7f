#!/usr/bin/python3
"""tif-detect end to end against the committed scikit-learn fixtures: fit with --sklearn_exact on
the raw training rows, score the held-out queries, compare scores (1e-9 relative) and decisions
(exact) with scikit-learn's score_samples and predict. Also checks that bad input fails cleanly."""
import os
import subprocess
import sys
import tempfile

import numpy as np

BIN = sys.argv[1]
FIXTURES = os.path.join(sys.argv[2], "tests", "models", "fixtures")
CASES = [("lof_clusters", 20, 0.05), ("lof_duplicates", 10, 0.1), ("lof_wide", 20, 0.05)]


def run(*args, ok=True):
    result = subprocess.run([BIN, *args], capture_output=True, text=True)
    if ok and result.returncode != 0:
        sys.exit(f"tif-detect {' '.join(args)} failed: {result.stderr}")
    return result


failures = 0
with tempfile.TemporaryDirectory() as tmp:
    for name, k, c in CASES:
        model = os.path.join(tmp, name + ".tifd")
        run("fit", "--kind", "lof", "--sklearn_exact", f"--n_neighbors={k}",
            f"--contamination={c}", "--input", os.path.join(FIXTURES, name + "_train.csv"),
            "--out", model)
        out = run("score", "--model", model, "--input",
                  os.path.join(FIXTURES, name + "_queries.csv")).stdout.strip().split("\n")
        assert out[0] == "score,trust,decision", out[0]
        scores = np.array([float(line.split(",")[0]) for line in out[1:]])
        decisions = np.array([1 if line.split(",")[2] == "trusted" else -1 for line in out[1:]])
        expected = np.loadtxt(os.path.join(FIXTURES, name + "_query_scores.csv"), delimiter=",")
        predict = np.loadtxt(os.path.join(FIXTURES, name + "_predict.csv"), delimiter=",")
        worst = np.max(np.abs(scores - expected) / np.abs(expected))
        mismatches = int(np.sum(decisions != predict))
        print(f"{name}: {len(scores)} queries, worst relative score error {worst:.2e}, "
              f"decision mismatches {mismatches}")
        if worst > 1e-9 or mismatches:
            failures += 1

    bad = os.path.join(tmp, "bad.csv")
    with open(bad, "w") as f:
        f.write("1,2,3\n4,5\n")
    r = run("fit", "--input", bad, "--out", os.path.join(tmp, "x.tifd"), ok=False)
    if r.returncode == 0 or "line 2 has 2 values" not in r.stderr:
        print("ragged CSV not rejected clearly:", r.stderr)
        failures += 1
    r = run("fit", "--kind", "svm", "--input", bad, "--out", os.path.join(tmp, "x.tifd"), ok=False)
    if r.returncode == 0 or "unknown detector kind" not in r.stderr:
        print("unknown kind not rejected:", r.stderr)
        failures += 1
    corrupt = os.path.join(tmp, "corrupt.tifd")
    with open(os.path.join(tmp, "lof_clusters.tifd"), "rb") as f:
        data = bytearray(f.read())
    data[len(data) // 2] ^= 0xFF
    with open(corrupt, "wb") as f:
        f.write(data)
    r = run("score", "--model", corrupt, "--input", os.path.join(FIXTURES, "lof_clusters_queries.csv"),
            ok=False)
    if r.returncode == 0 or "DATA_LOSS" not in r.stderr:
        print("corrupt model not rejected:", r.stderr)
        failures += 1

print(f"{3 + len(CASES) - failures} passed, {failures} failed")
sys.exit(1 if failures else 0)
