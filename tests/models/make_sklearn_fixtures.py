#!/usr/bin/python3
"""Generates the scikit-learn parity fixtures under tests/models/fixtures/.

Run with Debian's interpreter and python3-sklearn (1.2.1):
    /usr/bin/python3 tests/models/make_sklearn_fixtures.py
The outputs are committed; the C++ tests read them and never need Python.
"""
import os

import numpy as np
import sklearn
from sklearn.ensemble import IsolationForest
from sklearn.neighbors import LocalOutlierFactor

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "fixtures")


def save(name, array):
    np.savetxt(os.path.join(OUT, name), np.atleast_2d(array), delimiter=",", fmt="%.17g")


def lof_case(name, train, queries, n_neighbors=20, contamination=0.05):
    lof = LocalOutlierFactor(n_neighbors=n_neighbors, contamination=contamination, novelty=True)
    lof.fit(train)
    save(f"{name}_train.csv", train)
    save(f"{name}_queries.csv", queries)
    save(f"{name}_train_scores.csv", lof.negative_outlier_factor_.reshape(-1, 1))
    save(f"{name}_query_scores.csv", lof.score_samples(queries).reshape(-1, 1))
    save(f"{name}_predict.csv", lof.predict(queries).reshape(-1, 1))
    save(f"{name}_offset.csv", np.array([[lof.offset_]]))
    print(f"{name}: {train.shape} train, {queries.shape[0]} queries, algorithm {lof._fit_method}, "
          f"offset {lof.offset_:.6f}")


def main():
    os.makedirs(OUT, exist_ok=True)
    rng = np.random.default_rng(20261214)
    # Two Gaussian clusters plus a sprinkling of outliers, 5-D (k-d tree path).
    train = np.vstack([rng.normal(0, 1, (300, 5)), rng.normal(4, 0.5, (200, 5))])
    queries = np.vstack([rng.normal(0, 1, (60, 5)), rng.normal(4, 0.5, (30, 5)),
                         rng.uniform(-8, 8, (20, 5)), train[:10]])
    lof_case("lof_clusters", train, queries)

    # Duplicates: rows repeated more than k times, and queries that equal training points.
    base = rng.normal(0, 1, (150, 3))
    dup = np.vstack([base, np.repeat(base[:3], 25, axis=0), np.repeat(base[3:6], 5, axis=0)])
    dup_queries = np.vstack([base[:8], base[:3] + 1e-3, rng.normal(0, 1, (40, 3)),
                             rng.uniform(-6, 6, (10, 3))])
    lof_case("lof_duplicates", dup, dup_queries, n_neighbors=10, contamination=0.1)

    # 24-D (brute-force path in scikit-learn).
    wide = rng.normal(0, 1, (400, 24))
    wide_queries = np.vstack([rng.normal(0, 1, (50, 24)), rng.normal(0, 3, (20, 24))])
    lof_case("lof_wide", wide, wide_queries)

    # Isolation Forest ranking on the clusters data.
    forest = IsolationForest(n_estimators=100, max_samples="auto", contamination=0.05,
                             random_state=0).fit(train)
    save("iforest_query_scores.csv", forest.score_samples(queries).reshape(-1, 1))
    save("iforest_train_scores.csv", forest.score_samples(train).reshape(-1, 1))
    save("iforest_predict.csv", forest.predict(queries).reshape(-1, 1))
    with open(os.path.join(OUT, "VERSION"), "w") as f:
        f.write(f"scikit-learn {sklearn.__version__}, numpy {np.__version__}\n")


if __name__ == "__main__":
    main()
