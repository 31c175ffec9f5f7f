"""The trust filter between a PettingZoo-parallel-style environment's radio and its policy.

Any object with `reset()` and `step(actions)` that return per-agent observations (a dict keyed by
agent, as PettingZoo's ParallelEnv does; `reset` may also return (observations, infos), and
`step` returns (observations, rewards, terminations, truncations, infos)) can be wrapped; PettingZoo
itself is not needed. The user gives two small functions:

    extract(observation) -> the messages this agent's observation holds, either
        an array (n_agents, message_size), row j the message from the j-th agent of the roster
        (its own row: its own state; a row of NaN: nothing heard from that agent), or
        a mapping {agent name: message} (its own name: its own state; a name left out:
        nothing heard from that agent);
    insert(observation, messages) -> observation
        the observation with those messages replaced by `messages` (of the kind extract gave).

Agents are keyed by name, never by their place in an observation dict: the roster (the
`agents` argument, else the environment's `possible_agents`, else the agents of the first
reset) fixes each agent's sender index and its name at the service for the whole run. An agent
that terminates mid-episode (PettingZoo drops it from the observations) sends no frame from
then on, and its messages count as missing at the service (a sender that left): the others keep
their indices, so their detectors go on judging the right sender.

Each step, every present agent's messages go to the service as one swarm step; the policy sees
the observations with untrusted messages replaced by what the service recovered.
"""
from __future__ import annotations

from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from tif_trust.client import Array, StepResult, SwarmStream, TrustClient

Messages = Union[Array, Mapping[Any, Any]]


class TrustFilteredEnv:
    """Wraps `env`; `last_result` holds the service's decisions of the latest step, indexed by
    the roster (`agents`): last_result.trusted[i, j] is about what agents[i] got from agents[j].

    `agent_ids` are the agents' names at the service, one per roster agent (default drone_0,
    drone_1, ... in roster order, the names `TrustClient.fit_swarm` gives)."""

    def __init__(self, env: Any, client: TrustClient, swarm: str,
                 extract: Callable[[Any], Messages], insert: Callable[[Any, Messages], Any],
                 agent_ids: Optional[Sequence[str]] = None,
                 agents: Optional[Sequence[Any]] = None) -> None:
        self.env = env
        self._client = client
        self._swarm = swarm
        self._extract = extract
        self._insert = insert
        self._agent_ids = list(agent_ids) if agent_ids is not None else None
        self._roster: Optional[List[Any]] = list(agents) if agents is not None else None
        self._stream: Optional[SwarmStream] = None
        self.last_result: Optional[StepResult] = None

    @property
    def agents(self) -> Optional[List[Any]]:
        """The roster: every agent of the run in sender-index order (None before the first
        reset when neither `agents` nor the environment's `possible_agents` gave it)."""
        return self._roster

    def _roster_for(self, observations: Dict[Any, Any]) -> List[Any]:
        if self._roster is None:
            possible = getattr(self.env, "possible_agents", None)
            self._roster = list(possible) if possible is not None else list(observations)
        if self._agent_ids is not None and len(self._agent_ids) != len(self._roster):
            raise ValueError(f"{len(self._agent_ids)} agent_ids for {len(self._roster)} agents")
        return self._roster

    def _inbox(self, roster: List[Any], observations: Dict[Any, Any]
               ) -> Tuple[Array, Dict[Any, Messages]]:
        """The swarm step (roster x roster x message_size, NaN where nothing was heard or an
        agent is not there) and what extract gave for each present agent."""
        index = {a: k for k, a in enumerate(roster)}
        n = len(roster)
        extracted: Dict[Any, Messages] = {}
        rows: Dict[Tuple[int, int], Array] = {}
        for a, observation in observations.items():
            if a not in index:
                raise ValueError(f"agent {a!r} is not one of the agents {roster}")
            messages = self._extract(observation)
            extracted[a] = messages
            i = index[a]
            if isinstance(messages, Mapping):
                for sender, row in messages.items():
                    if sender not in index:
                        raise ValueError(f"extract gave a message from {sender!r}, not one of "
                                         f"the agents {roster}")
                    rows[i, index[sender]] = np.asarray(row, dtype=np.float64)
            else:
                array = np.asarray(messages, dtype=np.float64)
                if array.ndim != 2 or array.shape[0] != n:
                    raise ValueError(f"extract gave an array of shape {array.shape}; expected "
                                     f"one row per agent ({n}, message_size)")
                for j in range(n):
                    rows[i, j] = array[j]
        sizes = {r.shape for r in rows.values()}
        if len(sizes) != 1 or len(next(iter(sizes))) != 1:
            raise ValueError(f"extract gave messages of shapes {sorted(sizes)}; expected one "
                             f"message size")
        inbox = np.full((n, n, next(iter(sizes))[0]), np.nan)
        for (i, j), row in rows.items():
            # A sender that is no longer there sent nothing, whatever its row still shows.
            if roster[j] in observations:
                inbox[i, j] = row
        return inbox, extracted

    def _filter(self, observations: Dict[Any, Any]) -> Dict[Any, Any]:
        if not observations:
            return observations
        roster = self._roster_for(observations)
        inbox, extracted = self._inbox(roster, observations)
        if self._stream is None:
            names = self._agent_ids or [f"drone_{i}" for i in range(len(roster))]
            self._stream = self._client.stream(self._swarm, names)
        result = self._stream.step(inbox)
        self.last_result = result
        out = {}
        for a, observation in observations.items():
            out[a] = self._insert(observation,
                                  self._shown(roster, observations, extracted[a],
                                              result.values[roster.index(a)]))
        return out

    @staticmethod
    def _shown(roster: List[Any], observations: Dict[Any, Any], extracted: Messages,
               values: Array) -> Messages:
        """What the policy sees, of the kind extract gave: the service's values for the agents
        there (recovered, or predicted when missing); for an agent that has left, what the
        observation showed (the environment's own rendering of a departed agent)."""
        if isinstance(extracted, Mapping):
            shown: Dict[Any, Any] = {}
            for j, sender in enumerate(roster):
                if sender not in observations:
                    if sender in extracted:
                        shown[sender] = extracted[sender]
                elif sender in extracted or not np.isnan(values[j]).all():
                    shown[sender] = values[j].copy()
            return shown
        array = np.array(np.asarray(extracted, dtype=np.float64))
        for j, sender in enumerate(roster):
            if sender in observations:
                array[j] = values[j]
        return array

    def reset(self, *args: Any, **kwargs: Any) -> Any:
        """The environment's reset, filtered; a new episode for the service."""
        out = self.env.reset(*args, **kwargs)
        if self._stream is not None:
            self._stream.reset()
        if isinstance(out, tuple):
            observations, infos = out
            return self._filter(observations), infos
        return self._filter(out)

    def step(self, actions: Dict[Any, Any]) -> Tuple[Any, ...]:
        out = self.env.step(actions)
        return (self._filter(out[0]), *out[1:])

    def close(self) -> None:
        if self._stream is not None:
            self._stream.close()
            self._stream = None
        if hasattr(self.env, "close"):
            self.env.close()
