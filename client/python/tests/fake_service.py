"""A stand-in for tif-server's StreamFilter, in process, for the offline tests: it answers as
the server does in shape (one AgentVerdicts per frame, named by agent, in request order; senders
heard before in the episode but absent from a frame reported in `absent` with a prediction) with
simple rules of its own instead of a detector."""
from typing import Dict, Iterator, List, Set, Tuple

from tif_trust import RetryPolicy, TrustClient, pb

RECOVERED_SHIFT = 100.0


class FakeService:
    """Every message is trusted and shown as received, except those of (agent, sender) pairs
    in `untrusted`: untrusted, recovered as the message plus RECOVERED_SHIFT. An absent sender
    is predicted as its last message. Every request is kept in `requests`."""

    def __init__(self, untrusted: Set[Tuple[str, int]] = frozenset()) -> None:
        self.untrusted = set(untrusted)
        self.requests: List[pb.StreamFilterRequest] = []
        self.heard: Dict[Tuple[str, int], List[float]] = {}

    def StreamFilter(self, requests: Iterator[pb.StreamFilterRequest], metadata: object,
                     timeout: object) -> Iterator[pb.StreamFilterResponse]:
        for request in requests:
            self.requests.append(request)
            response = pb.StreamFilterResponse()
            for af in request.frames:
                if request.reset:
                    self.heard = {k: v for k, v in self.heard.items() if k[0] != af.agent}
                result = response.results.add(agent=af.agent, step=af.frame.step,
                                              condition_scale=1.0)
                present = set()
                for m in af.frame.messages:
                    present.add(m.sender)
                    values = list(m.values)
                    self.heard[(af.agent, m.sender)] = values
                    if (af.agent, m.sender) in self.untrusted:
                        result.verdicts.add(sender=m.sender, score=-9.0, trust=0.0,
                                            trusted=False, recovered=True,
                                            values=[v + RECOVERED_SHIFT for v in values])
                    else:
                        result.verdicts.add(sender=m.sender, score=1.0, trust=1.0, trusted=True,
                                            values=values)
                for (agent, sender), values in sorted(self.heard.items()):
                    if agent == af.agent and sender not in present:
                        result.absent.add(sender=sender, missing=True, recovered=True,
                                          values=values)
            yield response

    def frames(self, step: int) -> Dict[str, List[int]]:
        """The senders of each agent's frame in request `step`, by agent."""
        return {af.agent: [m.sender for m in af.frame.messages]
                for af in self.requests[step].frames}


def fake_client(service: FakeService) -> TrustClient:
    """A TrustClient whose calls go to `service` (its channel is never used)."""
    client = TrustClient("127.0.0.1:1", retry=RetryPolicy(max_attempts=1))
    client._stub = service  # type: ignore[assignment]
    return client
