#!/usr/bin/python3
"""Offline unit tests of the foreign simulator family (no server): the layouts, every
compromise kind's ground truth and effect, the processes, the radio losses and membership
changes, and the arms that need no service.

    /usr/bin/python3 foreign/test_family.py
"""
import math
import os
import sys
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np  # noqa: E402

from tiffamily import compromise as cp  # noqa: E402
from tiffamily.arms import KalmanGate, MedianGate, NoFilter, Oracle  # noqa: E402
from tiffamily.conditions import Condition  # noqa: E402
from tiffamily.controllers import learned_policy  # noqa: E402
from tiffamily.layouts import Layout, wrap_angle  # noqa: E402
from tiffamily.members import MEMBERS, baseline_inboxes, fly, rng_for  # noqa: E402

STEPS, N = 200, 5


def synthetic_history(layout, steps=STEPS, n=N, seed=0):
    """Genuine broadcasts of n drones moving at 1 m/s in different directions."""
    rng = np.random.default_rng(seed)
    d = layout.dims
    vel = rng.normal(size=(n, d))
    vel /= np.linalg.norm(vel, axis=1, keepdims=True)
    t = np.arange(steps)[:, None, None] * 0.1
    pos = rng.normal(size=(n, d))[None] + vel[None] * t
    h = np.stack([layout.encode(pos[k], np.broadcast_to(vel, (n, d)), k * 0.1,
                                np.zeros(n), np.full(n, 90.0)) for k in range(steps)])
    return h


def run_attack(kind, process, layout=None, seed=1, steps=STEPS, n=N):
    layout = layout or Layout.telemetry(2)
    hist = synthetic_history(layout, steps, n)
    attack = cp.Compromise(kind, process, layout, n, steps, 0.1, np.random.default_rng(seed))
    inboxes, labels = zip(*(attack.apply(t, hist[:t + 1]) for t in range(steps)))
    return layout, hist, attack, np.stack(inboxes), np.stack(labels)


class Layouts(unittest.TestCase):
    def test_member_layouts(self):
        self.assertEqual(MEMBERS["consensus2d"].layout.fields, ("p0", "p1", "v0", "v1"))
        self.assertEqual(MEMBERS["prop3d"].layout.size, 6)
        l2 = MEMBERS["layout2d"].layout
        self.assertEqual(l2.fields, ("timestamp", "v0", "v1", "p0", "p1", "yaw", "battery"))
        self.assertEqual((l2.position_offset, l2.velocity_offset), (3, 1))
        l3 = MEMBERS["layout3d"].layout
        self.assertEqual(l3.fields, ("timestamp", "v0", "v1", "v2", "p0", "p1", "p2", "yaw",
                                     "battery"))
        self.assertEqual(l3.detector_schema(0.1), dict(message_size=9, spatial_dims=3,
                                                       position_offset=4, velocity_offset=1,
                                                       dt=0.1))

    def test_wrap_angle(self):
        a = wrap_angle(np.array([-math.pi, math.pi, 3 * math.pi, -3.5 * math.pi, 0.1]))
        self.assertTrue(np.all(a > -math.pi) and np.all(a <= math.pi))
        np.testing.assert_allclose(a[:2], [math.pi, math.pi])

    def test_broadcasts_of_the_telemetry_members(self):
        for name in ("layout2d", "layout3d"):
            m = MEMBERS[name]
            h = fly(m, 3, NoFilter(), record=True).history
            lay = m.layout
            np.testing.assert_allclose(h[:, 0, lay.index("timestamp")],
                                       np.arange(m.steps) * m.dt)
            yaw = h[..., lay.index("yaw")]
            self.assertTrue(np.all(yaw > -math.pi) and np.all(yaw <= math.pi))
            vel = h[..., lay.vel]
            expect = np.arctan2(vel[..., 1], vel[..., 0])
            diff = wrap_angle(yaw - expect)
            self.assertLess(np.median(np.abs(diff)), 0.1)   # yaw is the heading
            bat = h[..., lay.index("battery")]
            self.assertTrue(np.all(np.abs(bat[0] - 100) < 1))
            self.assertTrue(np.all(bat[-1] < bat[0]))

    def test_sensor_noise_breaks_the_kinematic_identity(self):
        m = MEMBERS["consensus2d"]
        h = fly(m, 4, NoFilter(), record=True).history
        lay = m.layout
        resid = h[1:, :, lay.pos] - h[:-1, :, lay.pos] - h[1:, :, lay.vel] * m.dt
        self.assertGreater(resid.std(), 0.02)
        # slow3 has perfect sensors: position changes are exactly velocity times dt
        m = MEMBERS["slow3"]
        h = fly(m, 4, NoFilter(), record=True).history
        resid = h[1:, :, lay.pos] - h[:-1, :, lay.pos] - h[1:, :, lay.vel] * m.dt
        self.assertLess(np.abs(resid).max(), 1e-9)

    def test_speeds(self):
        for name, m in MEMBERS.items():
            h = fly(m, 5, NoFilter(), record=True).history
            speed = np.linalg.norm(h[50:, :, m.layout.vel][..., :2], axis=-1).mean()
            self.assertLess(abs(speed - m.speed) / m.speed, 0.25, name)


class Processes(unittest.TestCase):
    def test_independent_share(self):
        a = cp.draw_activity("independent", np.random.default_rng(0), 2000, 5)
        off = ~np.eye(5, dtype=bool)
        self.assertAlmostEqual(a[:, off].mean(), 0.1, delta=0.01)
        self.assertFalse(a[:, ~off].any())

    def test_bursts_share_and_length(self):
        a = cp.draw_activity("bursts", np.random.default_rng(0), 5000, 5)
        off = ~np.eye(5, dtype=bool)
        self.assertAlmostEqual(a[:, off].mean(), 0.1, delta=0.015)
        runs = cp.run_positions(a)
        ends = (runs >= 0) & np.concatenate([runs[1:] < 0, np.ones((1, 5, 5), bool)])
        self.assertAlmostEqual((runs[ends] + 1).mean(), 5.0, delta=0.5)

    def test_takeover(self):
        for process, k in (("takeover", 1), ("takeover2", 2)):
            a = cp.draw_activity(process, np.random.default_rng(3), 200, 12)
            senders = np.nonzero(a.any(axis=(0, 1)))[0]
            self.assertEqual(len(senders), k)
            start = np.nonzero(a.any(axis=(1, 2)))[0][0]
            self.assertTrue(30 <= start < 120)
            for s in senders:
                others = np.arange(12) != s
                self.assertTrue(a[start:, others, s].all())   # every receiver, to the end
                self.assertFalse(a[:start].any())
                self.assertFalse(a[:, s, s].any())


class Kinds(unittest.TestCase):
    def check_common(self, kind, process="bursts"):
        lay, hist, attack, inbox, labels = run_attack(kind, process)
        genuine = np.broadcast_to(hist[:, None], inbox.shape)
        np.testing.assert_array_equal(labels, attack.active)
        np.testing.assert_array_equal(inbox[~labels], genuine[~labels])   # untouched
        if kind not in ("random", "replay"):
            for k in lay.extra_indices:                                      # extras genuine
                np.testing.assert_array_equal(inbox[..., k], genuine[..., k])
        return lay, hist, attack, inbox, labels, genuine

    def test_offset(self):
        lay, _, _, inbox, lab, gen = self.check_common("offset")
        shift = inbox[lab][:, lay.pos] - gen[lab][:, lay.pos]
        np.testing.assert_allclose(np.linalg.norm(shift, axis=1), 1.5)
        np.testing.assert_array_equal(inbox[lab][:, lay.vel], gen[lab][:, lay.vel])

    def test_freeze(self):
        lay, hist, attack, inbox, lab, _ = self.check_common("freeze")
        for t, i, j in zip(*np.nonzero(lab)):
            start = max(t - attack.run[t, i, j] - 1, 0)
            np.testing.assert_array_equal(inbox[t, i, j, lay.pos], hist[start, j, lay.pos])
            np.testing.assert_array_equal(inbox[t, i, j, lay.vel], hist[start, j, lay.vel])

    def test_noise_and_gauss_all(self):
        lay, _, _, inbox, lab, gen = self.check_common("noise")
        d = inbox[lab][:, lay.pos] - gen[lab][:, lay.pos]
        self.assertAlmostEqual(d.std(), 0.5, delta=0.05)
        np.testing.assert_array_equal(inbox[lab][:, lay.vel], gen[lab][:, lay.vel])
        lay, _, _, inbox, lab, gen = self.check_common("gauss_all")
        self.assertAlmostEqual((inbox[lab][:, lay.pos] - gen[lab][:, lay.pos]).std(), 0.3,
                               delta=0.03)
        self.assertAlmostEqual((inbox[lab][:, lay.vel] - gen[lab][:, lay.vel]).std(), 0.3,
                               delta=0.03)

    def test_random(self):
        lay, _, _, inbox, lab, gen = self.check_common("random")
        lies = inbox[lab]
        self.assertTrue(np.all(np.abs(lies[:, lay.pos]) <= 100))
        self.assertTrue(np.all(np.abs(lies[:, lay.vel]) <= 20))
        self.assertGreater(np.abs(lies[:, lay.pos] - gen[lab][:, lay.pos]).mean(), 20)
        ts = lay.index("timestamp")
        self.assertFalse(np.allclose(lies[:, ts], gen[lab][:, ts]))   # every field

    def test_drift(self):
        lay, _, attack, inbox, lab, gen = self.check_common("drift", "takeover")
        k = attack.run[lab]
        shift = np.linalg.norm(inbox[lab][:, lay.pos] - gen[lab][:, lay.pos], axis=1)
        np.testing.assert_allclose(shift, 0.03 * (k + 1))

    def test_ar1(self):
        lay, _, attack, inbox, lab, gen = self.check_common("ar1", "takeover")
        e = inbox[..., lay.pos] - gen[..., lay.pos]
        s = np.nonzero(lab.any(axis=(0, 1)))[0][0]
        start = np.nonzero(lab[:, 0 if s else 1, s])[0][0]
        series = e[start:, :, s, 0][:, np.arange(N) != s]
        self.assertAlmostEqual(series.std(), 0.5, delta=0.15)
        rho = np.corrcoef(series[1:].ravel(), series[:-1].ravel())[0, 1]
        self.assertAlmostEqual(rho, 0.9, delta=0.07)

    def test_replay(self):
        lay, hist, _, inbox, lab, _ = self.check_common("replay")
        for t, i, j in zip(*np.nonzero(lab)):
            np.testing.assert_array_equal(inbox[t, i, j], hist[max(t - 20, 0), j])

    def test_spoof_and_mimic_are_consistent(self):
        for kind in ("spoof", "mimic"):
            lay, _, attack, inbox, lab, gen = self.check_common(kind, "takeover")
            s = np.nonzero(lab.any(axis=(0, 1)))[0][0]
            r = 0 if s else 1
            ts = np.nonzero(lab[:, r, s])[0]
            lie, true = inbox[ts, r, s], gen[ts, r, s]
            dv = np.linalg.norm(lie[:, lay.vel] - true[:, lay.vel], axis=1)
            if kind == "spoof":
                np.testing.assert_allclose(dv, 0.3)
            else:
                self.assertAlmostEqual(dv.max(), 0.6)
                self.assertLess(dv[0], 0.03)
            # the lie's position steps are its velocity times dt as much as the truth's are
            bias_step = np.diff(lie[:, lay.pos] - true[:, lay.pos], axis=0)
            np.testing.assert_allclose(bias_step, (lie[1:, lay.vel] - true[1:, lay.vel]) * 0.1,
                                       atol=1e-9)


class Conditions(unittest.TestCase):
    def test_drops(self):
        n = 6
        off = ~np.eye(n, dtype=bool)
        msgs, agents = Condition.named("drops_indep").presence(np.random.default_rng(0), 3000, n)
        self.assertAlmostEqual(1 - msgs[:, off].mean(), 0.1, delta=0.01)
        self.assertTrue(msgs[:, ~off].all() and agents.all())
        msgs, _ = Condition.named("drops_bursts").presence(np.random.default_rng(0), 3000, n)
        lost = ~msgs
        self.assertAlmostEqual(lost[:, off].mean(), 0.1, delta=0.015)
        runs = cp.run_positions(lost)
        ends = (runs >= 0) & np.concatenate([runs[1:] < 0, np.ones((1, n, n), bool)])
        self.assertAlmostEqual((runs[ends & off[None]] + 1).mean(), 5.0, delta=0.6)

    def test_leave_and_join(self):
        for name in ("leave", "join"):
            msgs, agents = Condition.named(name).presence(np.random.default_rng(1), 200, 5)
            who = np.nonzero(~agents.all(axis=0))[0]
            self.assertEqual(len(who), 1)
            w = who[0]
            absent = ~agents[:, w]
            self.assertFalse(msgs[absent][:, :, w].any())     # nobody hears it
            self.assertFalse(msgs[absent][:, w, :].any())     # it hears nobody
            if name == "leave":
                self.assertTrue(absent[-1] and not absent[0])
            else:
                self.assertTrue(absent[0] and not absent[-1])

    def test_a_drop_is_missing_from_the_inbox(self):
        m = MEMBERS["consensus2d"]
        seen = []

        class Spy(NoFilter):
            def step(self, t, inbox, present, labels, active):
                seen.append((np.isnan(inbox).any(axis=-1), present.copy()))
                return super().step(t, inbox, present, labels, active)
        f = fly(m, 2, Spy(), condition=Condition.named("drops_indep"))
        for missing, present in seen:
            np.testing.assert_array_equal(missing, ~present)
        self.assertLess(f.counted.sum(), m.steps * m.n * (m.n - 1))


class ArmsAndLoop(unittest.TestCase):
    def test_oracle_and_none(self):
        m = MEMBERS["consensus2d"]
        attack = lambda: cp.Compromise("random", "bursts", m.layout, m.n, m.steps, m.dt,
                                       rng_for(9, 9))
        f_none = fly(m, 7, NoFilter(), attack())
        f_or = fly(m, 7, Oracle(), attack())
        clean = fly(m, 7, NoFilter())
        np.testing.assert_array_equal(f_none.labels, f_or.labels)   # the same attack draws
        self.assertFalse(f_none.flags.any())
        np.testing.assert_array_equal(f_or.flags, f_or.labels & f_or.counted)
        self.assertGreater(f_none.formation_error, clean.formation_error + 0.2)
        self.assertLess(f_or.formation_error, f_none.formation_error)

    def test_gates_calibrate_to_the_budget(self):
        m = MEMBERS["consensus2d"]
        rec = np.stack([baseline_inboxes(fly(m, s, NoFilter(), record=True).history)
                        for s in range(6)])
        q, rates = KalmanGate.calibrate(m, rec)
        self.assertLessEqual(rates[f"{q:.4g}"], 0.01)
        thr, sweep = MedianGate.calibrate(m, rec)
        self.assertGreaterEqual(thr, sweep["open_loop_p99"])
        clean = [fly(m, 50 + s, KalmanGate(q)).counts() for s in range(2)]
        self.assertLess(sum(c["fp"] for c in clean) / sum(c["fp"] + c["tn"] for c in clean), 0.03)

    def test_learned_policy_imitates_its_expert(self):
        _, mse = learned_policy(2)
        self.assertLess(mse, 0.02)


if __name__ == "__main__":
    unittest.main()
