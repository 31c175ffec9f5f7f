"""TrustFilteredEnv keys agents by name: an agent that terminates mid-episode, or an observation
dict in another order, does not move any sender to another index (against the in-process
FakeService, no server)."""
import numpy as np
import pytest

from fake_service import RECOVERED_SHIFT, FakeService, fake_client
from tif_trust import TrustFilteredEnv

NAMES = ["a", "b", "c"]


def message(j, t):
    return np.array([10.0 * j + t, 0.5 * j, 1.0, 0.0])


class LeavingSwarm:
    """A PettingZoo-parallel-style environment of agents a, b, c. Agent `leaves` terminates at
    step `at` (that step's observation is its last) and is gone from then on. Each observation
    is {"radio": ...}: an array (3, 4) in possible_agents order, a departed agent rendered as
    zeros, or (as_mapping) a dict of the agents there. The observation dict comes in reversed
    order on odd steps."""

    def __init__(self, leaves="b", at=3, as_mapping=False):
        self.leaves, self.at, self.as_mapping = leaves, at, as_mapping
        self.possible_agents = list(NAMES)

    def _observe(self):
        order = self.agents if self.t % 2 == 0 else list(reversed(self.agents))
        if self.as_mapping:
            radio = {x: message(NAMES.index(x), self.t) for x in self.agents}
        else:
            radio = np.zeros((3, 4))
            for x in self.agents:
                radio[NAMES.index(x)] = message(NAMES.index(x), self.t)
        return {x: {"radio": radio.copy()} for x in order}

    def reset(self, seed=None):
        self.t = 0
        self.agents = list(NAMES)
        return self._observe(), {x: {} for x in self.agents}

    def step(self, actions):
        self.t += 1
        observations = self._observe()
        terminations = {x: x == self.leaves and self.t == self.at for x in self.agents}
        out = (observations, {x: 0.0 for x in self.agents}, terminations,
               {x: False for x in self.agents}, {x: {} for x in self.agents})
        self.agents = [x for x in self.agents if not terminations[x]]
        return out


def extract(observation):
    return observation["radio"]


def insert(observation, messages):
    return {**observation, "radio": messages}


def run(env, service, steps=6, **kwargs):
    """Every filtered observation of an episode, and the service's decisions."""
    client = fake_client(service)
    wrapped = TrustFilteredEnv(env, client, "s", extract, insert, **kwargs)
    observations, _ = wrapped.reset()
    seen, results = [observations], [wrapped.last_result]
    for _ in range(steps):
        observations, *_ = wrapped.step({x: None for x in observations})
        seen.append(observations)
        results.append(wrapped.last_result)
    wrapped.close()
    client.close()
    return seen, results


def test_an_agent_that_terminates_leaves_the_others_indices_alone():
    service = FakeService()
    seen, results = run(LeavingSwarm(leaves="b", at=3), service)
    assert service.frames(3) == {"drone_0": [1, 2], "drone_1": [0, 2], "drone_2": [0, 1]}
    for t in (4, 5, 6):
        assert set(seen[t]) == {"a", "c"}
        # b sends no frame and counts as missing; c is still sender 2, a still sender 0.
        assert service.frames(t) == {"drone_0": [2], "drone_2": [0]}
        assert list(results[t].sent) == [True, False, True]
        assert results[t].missing[0, 1] and results[t].missing[2, 1]
        np.testing.assert_array_equal(seen[t]["a"]["radio"][2], message(2, t))
        np.testing.assert_array_equal(seen[t]["c"]["radio"][0], message(0, t))
        # The policy sees the environment's own rendering of the departed agent, not the
        # service's prediction of where it would be.
        np.testing.assert_array_equal(seen[t]["a"]["radio"][1], np.zeros(4))


def test_decisions_follow_the_agent_whatever_the_dict_order():
    service = FakeService(untrusted={("drone_0", 2)})  # a does not trust what c says
    seen, results = run(LeavingSwarm(leaves="b", at=3), service)
    for t, observations in enumerate(seen):
        assert not results[t].trusted[0, 2] and results[t].trusted[2, 0]
        np.testing.assert_array_equal(observations["a"]["radio"][2],
                                      message(2, t) + RECOVERED_SHIFT)
        np.testing.assert_array_equal(observations["c"]["radio"][0], message(0, t))
        np.testing.assert_array_equal(observations["c"]["radio"][2], message(2, t))


def test_a_mapping_of_messages_by_name():
    service = FakeService()
    seen, results = run(LeavingSwarm(leaves="b", at=3, as_mapping=True), service)
    assert service.frames(2) == {"drone_0": [1, 2], "drone_1": [0, 2], "drone_2": [0, 1]}
    for t in (4, 5, 6):
        assert service.frames(t) == {"drone_0": [2], "drone_2": [0]}
        assert set(seen[t]["a"]["radio"]) == {"a", "c"}
        np.testing.assert_array_equal(seen[t]["a"]["radio"]["c"], message(2, t))


def test_a_lost_message_in_a_mapping_is_shown_as_predicted():
    class Lossy(LeavingSwarm):
        def _observe(self):
            observations = super()._observe()
            if self.t == 2:
                del observations["a"]["radio"]["c"]  # a lost packet from c to a
            return observations

    service = FakeService()
    seen, results = run(Lossy(leaves=None, as_mapping=True), service, steps=3)
    assert service.frames(2)["drone_0"] == [1]
    assert results[2].missing[0, 2]
    np.testing.assert_array_equal(seen[2]["a"]["radio"]["c"], message(2, 1))


def test_names_at_the_service_and_the_roster_can_be_given():
    service = FakeService()
    env = LeavingSwarm(leaves="c", at=1)
    del env.possible_agents  # an environment without possible_agents ...
    run(env, service, steps=2, agents=["c", "b", "a"], agent_ids=["x2", "x1", "x0"])
    # ... with the roster given: c is sender 0 and x2 at the service.
    assert service.frames(0) == {"x2": [1, 2], "x1": [0, 2], "x0": [0, 1]}
    assert service.frames(2) == {"x1": [2], "x0": [1]}


def test_a_reset_starts_a_new_episode_at_the_service():
    service = FakeService()
    client = fake_client(service)
    wrapped = TrustFilteredEnv(LeavingSwarm(), client, "s", extract, insert)
    wrapped.reset()
    wrapped.step({})
    wrapped.reset()
    assert [r.reset for r in service.requests] == [True, False, True]
    assert wrapped.last_result.step == 0
    wrapped.close()


def test_an_array_of_the_wrong_shape_is_refused():
    client = fake_client(FakeService())
    wrapped = TrustFilteredEnv(LeavingSwarm(), client, "s", lambda o: o["radio"][:2], insert)
    with pytest.raises(ValueError, match="one row per agent"):
        wrapped.reset()
