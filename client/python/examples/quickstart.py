"""The quickstart of client/python/README.md: fit three drones' detectors on clean flights,
then stream a flight in which drone 2's position, as drone 0 hears it, is shifted by 4 m."""
import math
import os

import numpy as np

from tif_trust import TrustClient, detector_spec


def flight(seed, steps=100, spoof_at=None):
    """Three drones abreast; inbox[t, i, j] is what drone i heard from drone j at step t as
    [x, y, vx, vy] (inbox[t, i, i]: drone i's own state)."""
    rng = np.random.default_rng(seed)
    heading = rng.uniform(0, 2 * math.pi)
    v = np.array([math.cos(heading), math.sin(heading)])
    across = np.array([-v[1], v[0]])
    inbox = np.zeros((steps, 3, 3, 4))
    for t in range(steps):
        for j in range(3):
            state = np.concatenate([v * t * 0.1 + 2.0 * j * across, v])
            inbox[t, :, j] = state + rng.normal(0, 0.02, 4)
    if spoof_at is not None:
        inbox[spoof_at:, 0, 2, 0] += 4.0
    return inbox


with TrustClient(os.environ.get("TIF_ADDRESS", "127.0.0.1:50051")) as client:
    detectors = client.fit_swarm("quickstart", [flight(seed) for seed in range(10)],
                                 detector_spec())
    print(f"fitted {len(detectors)} detectors, e.g. {detectors[0].name}: "
          f"{detectors[0].baseline_vectors} vectors, threshold {detectors[0].threshold:.3f}")
    with client.stream("quickstart") as stream:
        for t, step in enumerate(flight(seed=99, spoof_at=60)):
            result = stream.step(step)
            if t in (59, 60, 61):
                print(f"step {t}: drone 0 trusts drone 2: {result.trusted[0, 2]}, "
                      f"x heard {step[0, 2, 0]:.2f}, x shown to the policy "
                      f"{result.values[0, 2, 0]:.2f}")
