"""The trust filter between a PettingZoo-parallel-style environment's radio and its policy.

Any object with `reset()` and `step(actions)` that return per-agent observations (a dict keyed by
agent, as PettingZoo's ParallelEnv does; `reset` may also return (observations, infos), and
`step` returns (observations, rewards, terminations, truncations, infos)) can be wrapped; PettingZoo
itself is not needed. The user gives two small functions:

    extract(observation) -> array (n_agents, message_size)
        the messages this agent's observation holds, row j the message from agent j (its own
        row: its own state);
    insert(observation, messages) -> observation
        the observation with those messages replaced by `messages` (same shape).

Each step, every agent's messages go to the service as one swarm step; the policy sees the
observations with untrusted messages replaced by what the service recovered.
"""
from __future__ import annotations

from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from tif_trust.client import Array, StepResult, SwarmStream, TrustClient


class TrustFilteredEnv:
    """Wraps `env`; `last_result` holds the service's decisions of the latest step."""

    def __init__(self, env: Any, client: TrustClient, swarm: str,
                 extract: Callable[[Any], Array], insert: Callable[[Any, Array], Any],
                 agent_ids: Optional[Sequence[str]] = None) -> None:
        self.env = env
        self._client = client
        self._swarm = swarm
        self._extract = extract
        self._insert = insert
        self._agent_ids = list(agent_ids) if agent_ids is not None else None
        self._stream: Optional[SwarmStream] = None
        self.last_result: Optional[StepResult] = None

    def _agents(self, observations: Dict[Any, Any]) -> List[Any]:
        return list(observations.keys())

    def _filter(self, observations: Dict[Any, Any]) -> Dict[Any, Any]:
        agents = self._agents(observations)
        inbox = np.stack([np.asarray(self._extract(observations[a]), dtype=np.float64)
                          for a in agents])
        if inbox.shape[0] != inbox.shape[1]:
            raise ValueError(f"extract gave {inbox.shape[1]} messages per agent for "
                             f"{inbox.shape[0]} agents; expected one row per agent")
        if self._stream is None:
            names = self._agent_ids or [f"drone_{i}" for i in range(len(agents))]
            self._stream = self._client.stream(self._swarm, names)
        self.last_result = self._stream.step(inbox)
        return {a: self._insert(observations[a], self.last_result.values[i])
                for i, a in enumerate(agents)}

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
