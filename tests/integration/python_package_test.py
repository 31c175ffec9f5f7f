#!/usr/bin/python3
"""The Python package (client/python, tif_trust) against real tif-server processes: fitting and
streaming a compromised flight in 2D and in 3D, the PettingZoo-style adapter on a small Python
environment (also with an agent that terminates mid-episode),
errors with their google.rpc details, pagination, TLS and mutual TLS, tokens from a file and the
environment, and bit-for-bit parity with the C++ client on a flight recorded by tif-flight.

    python_package_test.py <bin dir> <python dir (build/python)>
"""
import json
import math
import os
import subprocess
import sys
import tempfile
import unittest

BIN = sys.argv.pop(1)
sys.path.insert(0, sys.argv.pop(1))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import grpc  # noqa: E402
import numpy as np  # noqa: E402

import tif_trust  # noqa: E402
from tif_server_process import TifServer  # noqa: E402
from tif_trust import TlsConfig, TrustClient, TrustError, TrustFilteredEnv, detector_spec  # noqa: E402


class Server(TifServer):
    """tif-server with a data directory of its own."""

    def __init__(self, *flags):
        self.dir = tempfile.TemporaryDirectory()
        super().__init__(BIN, "--data_dir=" + self.dir.name, *flags)

    def close(self):
        super().close()
        self.dir.cleanup()


class LineSwarm:
    """A small PettingZoo-parallel-style environment: n drones flying abreast at constant speed
    with a little sensor noise. Each observation is {"state": own [x, y, vx, vy],
    "radio": array (n, 4), row j the message from drone j (row i: its own state)}. From
    `spoof_step` on, drone 2's messages to drone 0 are shifted by `offset` metres in x."""

    def __init__(self, n=3, steps=120, seed=0, spoof_step=None, offset=4.0):
        self.n, self.steps, self.seed = n, steps, seed
        self.spoof_step, self.offset = spoof_step, offset
        self.agents = [f"uav{i}" for i in range(n)]
        self.episode = 0

    def _observe(self):
        rng = self.rng
        true = np.zeros((self.n, 4))
        for i in range(self.n):
            true[i] = [self.v[0] * self.t * 0.1 - self.across[0] * 2.0 * i,
                       self.v[1] * self.t * 0.1 + self.across[1] * 2.0 * i, self.v[0], self.v[1]]
        sensed = true + rng.normal(0, [0.02, 0.02, 0.02, 0.02], size=true.shape)
        obs = {}
        for i, a in enumerate(self.agents):
            radio = sensed.copy()
            if self.spoof_step is not None and self.t >= self.spoof_step and i == 0:
                radio[2, 0] += self.offset
            obs[a] = {"state": sensed[i].copy(), "radio": radio}
        return obs

    def reset(self, seed=None):
        self.rng = np.random.default_rng(self.seed * 1000 + self.episode if seed is None else seed)
        self.episode += 1
        heading = self.rng.uniform(0, 2 * math.pi)
        speed = self.rng.uniform(0.8, 1.2)
        self.v = (speed * math.cos(heading), speed * math.sin(heading))
        self.across = (math.sin(heading), math.cos(heading))
        self.t = 0
        return self._observe(), {a: {} for a in self.agents}

    def step(self, actions):
        self.t += 1
        done = self.t >= self.steps
        return (self._observe(), {a: 0.0 for a in self.agents}, {a: done for a in self.agents},
                {a: False for a in self.agents}, {a: {} for a in self.agents})


class LineSwarm3D(LineSwarm):
    """LineSwarm in space: [x, y, z, vx, vy, vz] messages, the line climbing at `climb` m/s
    from `altitude`."""

    def _observe(self):
        rng = self.rng
        true = np.zeros((self.n, 6))
        for i in range(self.n):
            true[i] = [self.v[0] * self.t * 0.1 - self.across[0] * 2.0 * i,
                       self.v[1] * self.t * 0.1 + self.across[1] * 2.0 * i,
                       self.altitude + self.climb * self.t * 0.1,
                       self.v[0], self.v[1], self.climb]
        sensed = true + rng.normal(0, 0.02, size=true.shape)
        obs = {}
        for i, a in enumerate(self.agents):
            radio = sensed.copy()
            if self.spoof_step is not None and self.t >= self.spoof_step and i == 0:
                radio[2, 0] += self.offset
            obs[a] = {"state": sensed[i].copy(), "radio": radio}
        return obs

    def reset(self, seed=None):
        self.altitude, self.climb = 0.0, 0.0
        _, infos = super().reset(seed)  # the heading and speed (its observation is dropped)
        self.altitude = self.rng.uniform(15, 25)
        self.climb = self.rng.uniform(-0.3, 0.3)
        return self._observe(), infos


class LeavingLineSwarm(LineSwarm):
    """LineSwarm in which agent `leaves` terminates at step `at` (PettingZoo: its last
    observation) and is gone from then on: no observation of its own, and the others' radios
    render it as zeros."""

    def __init__(self, leaves="uav1", at=50, **kwargs):
        super().__init__(**kwargs)
        self.leaves, self.at = leaves, at
        self.possible_agents = list(self.agents)

    def _observe(self):
        obs = super()._observe()
        if self.t > self.at:
            k = self.possible_agents.index(self.leaves)
            obs.pop(self.leaves)
            for o in obs.values():
                o["radio"][k] = 0.0
        return obs

    def step(self, actions):
        obs, rewards, terminations, truncations, infos = super().step(actions)
        live = list(obs)
        return (obs, {a: rewards[a] for a in live},
                {a: terminations[a] or (a == self.leaves and self.t == self.at) for a in live},
                {a: truncations[a] for a in live}, {a: infos[a] for a in live})


def record(env, episodes):
    """Whole-swarm recordings (steps, n, n, 4) of `episodes` flights of `env`."""
    out = []
    for _ in range(episodes):
        obs, _ = env.reset()
        steps = [np.stack([obs[a]["radio"] for a in env.agents])]
        for _ in range(env.steps - 1):
            obs, *_ = env.step({})
            steps.append(np.stack([obs[a]["radio"] for a in env.agents]))
        out.append(np.stack(steps))
    return out


class PackageTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.server = Server()
        cls.client = TrustClient(cls.server.address)
        cls.baseline = record(LineSwarm(seed=1), 12)
        detectors = cls.client.fit_swarm("line", cls.baseline, detector_spec())
        assert len(detectors) == 3

    @classmethod
    def tearDownClass(cls):
        cls.client.close()
        cls.server.close()

    def test_fitted_detectors_describe_their_fit(self):
        d = self.client.get_detector("swarms/line/agents/drone_0")
        self.assertEqual(d.name, "swarms/line/agents/drone_0")
        self.assertEqual(d.baseline_episodes, 12)
        self.assertGreater(d.baseline_vectors, 0)
        self.assertGreater(d.calibration_vectors, 0)
        self.assertEqual(d.senders_per_frame, 2)
        self.assertEqual(d.spec.kind, "dynamics")

    def test_a_spoofed_sender_is_caught_and_recovered_in_the_stream(self):
        flight = record(LineSwarm(seed=2, spoof_step=60), 1)[0]
        untrusted_clean = 0
        with self.client.stream("line") as stream:
            for t in range(flight.shape[0]):
                result = stream.step(flight[t])
                self.assertEqual(result.values.shape, flight[t].shape)
                for i in range(3):
                    for j in range(3):
                        if i == 0 and j == 2 and t >= 60:
                            continue
                        untrusted_clean += 0 if result.trusted[i, j] else 1
                if t == 60:
                    spoofed = (result.trusted[0, 2], result.recovered[0, 2],
                               result.values[0, 2, 0], flight[t, 0, 2, 0] - 4.0)
        trusted, recovered, shown_x, true_x = spoofed
        self.assertFalse(trusted)
        self.assertTrue(recovered)
        self.assertLess(abs(shown_x - true_x), 1.0)
        self.assertLessEqual(untrusted_clean, 0.05 * flight.shape[0] * 6)

    def test_the_adapter_filters_a_parallel_env(self):
        env = LineSwarm(seed=3, spoof_step=40)

        def extract(observation):
            return observation["radio"]

        def insert(observation, messages):
            return {**observation, "radio": messages}

        wrapped = TrustFilteredEnv(env, self.client, "line", extract, insert)
        obs, infos = wrapped.reset()
        self.assertEqual(set(obs), set(env.agents))
        flagged_spoof = 0
        for t in range(1, env.steps):
            obs, rewards, terminations, truncations, infos = wrapped.step({})
            r = wrapped.last_result
            if t >= 40 and not r.trusted[0, 2]:
                flagged_spoof += 1
                # The policy sees the recovered message, not the shifted one.
                self.assertLess(abs(obs["uav0"]["radio"][2, 0] - obs["uav1"]["radio"][2, 0]),
                                1.0)
        # Flagged from the first shifted message until the track re-synchronises on the
        # persistent offset (resync_after: 50 agreeing untrusted messages).
        self.assertGreaterEqual(flagged_spoof, 45)
        # A second episode starts a new one at the service (step 0 again, reset).
        wrapped.reset()
        self.assertEqual(wrapped.last_result.step, 0)
        wrapped.close()

    def test_the_adapter_with_an_agent_that_terminates_mid_episode(self):
        """uav1 terminates at step 50; drone 2's messages to drone 0 are spoofed from step 70:
        uav0 and uav2 keep their sender indices, so the spoof is still caught at [0, 2] and
        uav1 is a missing sender, not a spoof."""
        env = LeavingLineSwarm(leaves="uav1", at=50, seed=6, spoof_step=70)
        wrapped = TrustFilteredEnv(env, self.client, "line", lambda o: o["radio"],
                                   lambda o, m: {**o, "radio": m})
        obs, _ = wrapped.reset()
        flagged_spoof, untrusted_clean = 0, 0
        for t in range(1, env.steps):
            obs, rewards, terminations, truncations, infos = wrapped.step({})
            r = wrapped.last_result
            self.assertEqual(set(obs), {"uav0", "uav2"} if t > 50 else set(env.agents))
            if t <= 50:
                continue
            self.assertEqual(list(r.sent), [True, False, True])
            self.assertTrue(r.response.results[0].agent == "drone_0" and
                            r.response.results[1].agent == "drone_2")
            # The departed agent is reported missing (predicted for a while), never judged.
            self.assertEqual([v.sender for v in r.response.results[0].verdicts], [2])
            self.assertEqual([v.sender for v in r.response.results[1].verdicts], [0])
            if t <= 60:
                self.assertTrue(r.missing[0, 1] and r.missing[2, 1])
            # What the policy sees of the departed agent: the environment's zeros.
            self.assertTrue((obs["uav0"]["radio"][1] == 0).all())
            untrusted_clean += int(not r.trusted[2, 0]) + int(t < 70 and not r.trusted[0, 2])
            if t >= 70 and not r.trusted[0, 2]:
                flagged_spoof += 1
                self.assertLess(abs(obs["uav0"]["radio"][2, 0] - obs["uav2"]["radio"][2, 0]),
                                1.0)
        self.assertGreaterEqual(flagged_spoof, 45)
        self.assertLessEqual(untrusted_clean, 5)
        wrapped.close()

    def test_errors_carry_their_details(self):
        with self.assertRaises(TrustError) as missing:
            self.client.get_detector("swarms/line/agents/nobody")
        self.assertEqual(missing.exception.code, grpc.StatusCode.NOT_FOUND)
        self.assertEqual(missing.exception.resource_name, "swarms/line/agents/nobody")
        with self.assertRaises(TrustError) as bad:
            self.client.fit("line", "bad", 0, self.baseline[:2], detector_spec(kind="nope"))
        self.assertEqual(bad.exception.code, grpc.StatusCode.INVALID_ARGUMENT)
        self.assertIn("spec.kind", [v.field for v in bad.exception.field_violations])
        with self.assertRaises(TrustError) as name:
            self.client.get_detector("swarms/line/drone_0")
        self.assertEqual([v.field for v in name.exception.field_violations], ["name"])

    def test_listing_goes_page_by_page(self):
        for k in range(4):
            self.client.fit("pages", f"a{k}", 0, self.baseline[:3])
        pages = list(self.client.list_detector_pages("swarms/pages", page_size=3))
        self.assertEqual([len(p.detectors) for p in pages], [3, 1])
        self.assertEqual([d.agent for d in self.client.list_detectors("swarms/pages", 2)],
                         ["a0", "a1", "a2", "a3"])
        self.client.delete_detector("swarms/pages/agents/a0")
        self.assertEqual(len(list(self.client.list_detectors("swarms/pages"))), 3)

    def test_a_bad_page_token_names_the_field(self):
        with self.assertRaises(TrustError) as bad:
            self.client._with_retries(lambda: self.client._stub.ListDetectors(
                tif_trust.pb.ListDetectorsRequest(parent="swarms/line", page_token="x"),
                metadata=[], timeout=5))
        self.assertEqual([v.field for v in bad.exception.field_violations], ["page_token"])


class SpaceTest(unittest.TestCase):
    def test_a_3d_swarm_round_trip(self):
        """A 3D user's first calls: detector_spec(spatial_dims=3) without a layout, a fit of
        [x, y, z, vx, vy, vz] messages, and a spoofed flight through the stream."""
        server = Server()
        try:
            with TrustClient(server.address) as client:
                spec = detector_spec(spatial_dims=3)
                # Twice the 2D baseline: the 3D model has more to learn (with 12 flights, 6% of
                # the clean messages of this flight were flagged; with 24, 0.3%).
                baseline = record(LineSwarm3D(seed=7), 24)
                self.assertEqual(baseline[0].shape[1:], (3, 3, 6))
                detectors = client.fit_swarm("space", baseline, spec)
                schema = detectors[0].spec.schema
                self.assertEqual((schema.message_size, schema.spatial_dims,
                                  schema.position_offset, schema.velocity_offset), (6, 3, 0, 3))
                flight = record(LineSwarm3D(seed=8, spoof_step=60), 1)[0]
                untrusted_clean, flagged = 0, 0
                with client.stream("space") as stream:
                    for t in range(flight.shape[0]):
                        r = stream.step(flight[t])
                        self.assertEqual(r.values.shape, (3, 3, 6))
                        for i in range(3):
                            for j in range(3):
                                if i == 0 and j == 2 and t >= 60:
                                    flagged += int(not r.trusted[i, j])
                                else:
                                    untrusted_clean += int(not r.trusted[i, j])
                        if t == 60:
                            self.assertFalse(r.trusted[0, 2])
                            self.assertTrue(r.recovered[0, 2])
                            np.testing.assert_allclose(r.values[0, 2], flight[t, 0, 2] -
                                                       [4.0, 0, 0, 0, 0, 0], atol=1.0)
                self.assertGreaterEqual(flagged, 45)
                self.assertLessEqual(untrusted_clean, 0.05 * flight.shape[0] * 6)
        finally:
            server.close()


class QuotaTest(unittest.TestCase):
    def test_a_full_quota_says_when_to_retry(self):
        server = Server("--max_streams_per_client=1")
        try:
            with TrustClient(server.address) as client:
                baseline = record(LineSwarm(seed=4), 4)
                client.fit_swarm("q", baseline)
                # One open stream (answered once, so the server holds it) takes the quota; a
                # second is refused with RetryInfo.
                first = client.stream("q")
                first.step(baseline[0][0])
                second = client.stream("q")
                with self.assertRaises(TrustError) as refused:
                    second.step(baseline[0][0])
                self.assertEqual(refused.exception.code, grpc.StatusCode.RESOURCE_EXHAUSTED)
                self.assertIsNotNone(refused.exception.retry_delay)
                first.close()
        finally:
            server.close()


class SecurityTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.dir = tempfile.TemporaryDirectory()
        d = cls.dir.name

        def run(*cmd):
            subprocess.run(cmd, check=True, capture_output=True)
        run("openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "2", "-subj",
            "/CN=tif-test-ca", "-keyout", f"{d}/ca.key", "-out", f"{d}/ca.pem")
        for name, ext in (("server", "subjectAltName=DNS:localhost,IP:127.0.0.1\n"),
                          ("client", "extendedKeyUsage=clientAuth\n")):
            run("openssl", "req", "-newkey", "rsa:2048", "-nodes", "-subj", f"/CN={name}",
                "-keyout", f"{d}/{name}.key", "-out", f"{d}/{name}.csr")
            with open(f"{d}/{name}.ext", "w") as f:
                f.write(ext)
            run("openssl", "x509", "-req", "-days", "2", "-in", f"{d}/{name}.csr", "-CA",
                f"{d}/ca.pem", "-CAkey", f"{d}/ca.key", "-CAcreateserial", "-extfile",
                f"{d}/{name}.ext", "-out", f"{d}/{name}.pem")
        cls.token = "alpha-token-0123456789"
        with open(f"{d}/tokens", "w") as f:
            f.write(f"alpha {cls.token}\n")
        with open(f"{d}/token", "w") as f:
            f.write(cls.token + "\n")
        cls.server = Server(f"--tls_cert={d}/server.pem", f"--tls_key={d}/server.key",
                            f"--tls_client_ca={d}/ca.pem", f"--auth_token_file={d}/tokens")

    @classmethod
    def tearDownClass(cls):
        cls.server.close()
        cls.dir.cleanup()

    def tls(self, with_client_cert=True):
        d = self.dir.name
        if with_client_cert:
            return TlsConfig(ca_file=f"{d}/ca.pem", cert_file=f"{d}/client.pem",
                             key_file=f"{d}/client.key")
        return TlsConfig(ca_file=f"{d}/ca.pem")

    def test_mutual_tls_with_a_token_from_a_file(self):
        with TrustClient(self.server.address, tls=self.tls(),
                         token_file=f"{self.dir.name}/token") as client:
            baseline = record(LineSwarm(seed=5), 4)
            client.fit("alpha", "drone_0", 0, baseline)
            self.assertEqual([d.agent for d in client.list_detectors("swarms/alpha")],
                             ["drone_0"])

    def test_the_token_comes_from_the_environment(self):
        os.environ["TIF_TOKEN"] = self.token
        try:
            with TrustClient(self.server.address, tls=self.tls()) as client:
                list(client.list_detectors("swarms/alpha"))
        finally:
            del os.environ["TIF_TOKEN"]
        with TrustClient(self.server.address, tls=self.tls()) as client:
            with self.assertRaises(TrustError) as refused:
                list(client.list_detectors("swarms/alpha"))
            self.assertEqual(refused.exception.code, grpc.StatusCode.UNAUTHENTICATED)

    def test_no_client_certificate_no_call(self):
        with TrustClient(self.server.address, tls=self.tls(with_client_cert=False),
                         token=self.token, retry=tif_trust.RetryPolicy(max_attempts=1),
                         timeout=5) as client:
            with self.assertRaises(TrustError) as refused:
                list(client.list_detectors("swarms/alpha"))
            self.assertEqual(refused.exception.code, grpc.StatusCode.UNAVAILABLE)


class ParityTest(unittest.TestCase):
    def test_the_python_stream_decides_as_the_cpp_client(self):
        """The same recorded compromised flight through the C++ client (tif-flight) and through
        the package: identical trust decisions and identical values, bit for bit."""
        server = Server()
        try:
            with tempfile.TemporaryDirectory() as d:
                path = os.path.join(d, "flight.json")
                source = os.path.dirname(os.path.dirname(os.path.dirname(
                    os.path.abspath(__file__))))
                subprocess.run([os.path.join(BIN, "tif-flight"), "--server", server.address,
                                "--swarm", "cpp", "--out", path, "--policy",
                                os.path.join(source, "models", "policy_3drones.tifp")],
                               check=True, capture_output=True)
                with open(path) as f:
                    recorded = json.load(f)
            baseline = [np.array(e) for e in recorded["baseline"]]
            flight = np.array(recorded["flight"])
            with TrustClient(server.address) as client:
                client.fit_swarm("python", baseline, detector_spec(dt=0.1))
                cpp = client.get_detector("swarms/cpp/agents/drone_1")
                py = client.get_detector("swarms/python/agents/drone_1")
                self.assertEqual(cpp.threshold, py.threshold)
                values, trusted = [], []
                with client.stream("python") as stream:
                    for t in range(flight.shape[0]):
                        r = stream.step(flight[t])
                        values.append(r.values)
                        trusted.append(r.trusted)
            np.testing.assert_array_equal(np.array(trusted), np.array(recorded["trusted"]))
            np.testing.assert_array_equal(np.array(values), np.array(recorded["values"]))
            self.assertGreater(int((~np.array(trusted)).sum()), 0)
        finally:
            server.close()


if __name__ == "__main__":
    unittest.main(verbosity=2)
