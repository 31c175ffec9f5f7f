"""The TIF service as an arm, through its public Python client (tif_trust) only.

Two ways of talking to the service, chosen by what the flight needs:

* a whole swarm step per request on one `TrustClient.stream` (StreamFilter), when every drone
  hears every peer; the stream's `values` are what the controllers see (its rule for a
  withheld message: what was shown the step before);
* one unary `Filter` call per receiver, when messages can be missing (radio losses, a drone
  leaving or joining): `SwarmStream.step` takes a dense (n, n, size) array and has no way to
  say "this message did not arrive", so the frames are built with the package's `pb` messages
  and sent one receiver at a time. A refused frame (the service answers an error) is counted
  with its error text; that drone is then shown what it received (fail-open) that step.

The adaptive attacker's probes are score-only StreamFilter requests (the proto's
`score_only`, which commits nothing) sent on a separate stream of our own: the package's
`SwarmStream` always asks for `reset` on its first request, which must not reach the detectors
in the middle of a flight.
"""
from __future__ import annotations

import collections
import queue
import time
from typing import Any, Dict, List, Optional

import grpc
import numpy as np

from tiffamily.arms import Arm

MAX_ERROR_TEXTS = 8


def import_tif():
    """tif_trust, imported late so that everything else runs without it (the unit tests)."""
    import tif_trust
    return tif_trust


def agent_names(n: int) -> List[str]:
    return [f"drone_{i}" for i in range(n)]


class TifArm(Arm):
    name = "tif"

    def __init__(self, client: Any, swarm: str, address: str) -> None:
        self.client, self.swarm, self.address = client, swarm, address
        self.stream: Optional[Any] = None
        self.prober: Optional[_ScoreStream] = None
        self.errors: "collections.Counter[str]" = collections.Counter()

    # --- a flight ------------------------------------------------------------------------------

    def begin(self, member, world, steps):
        super().begin(member, world, steps)
        self.names = agent_names(self.n)
        self.dense = bool(world.messages.all())
        self.shown_before: Optional[np.ndarray] = None
        self.refused_frames = 0
        self.frames = 0
        self.unscored = 0
        self.rpc_errors = 0
        self.rpc_seconds = 0.0
        self.flight_errors: "collections.Counter[str]" = collections.Counter()
        if self.dense:
            if self.stream is None:
                self.stream = self.client.stream(self.swarm)
            self.stream.reset()
        else:
            for name in self.names:
                try:
                    self.client.reset_agent(f"swarms/{self.swarm}/agents/{name}")
                except Exception as e:   # noqa: BLE001 -- counted, not fatal
                    self._error(e)

    def _error(self, e: Exception) -> None:
        text = getattr(e, "message", None) or str(e)
        code = getattr(e, "code", None)
        key = f"{getattr(code, 'name', code)}: {text}"[:300]
        self.rpc_errors += 1
        self.flight_errors[key] += 1
        self.errors[key] += 1

    def step(self, t, inbox, present, labels, active):
        t0 = time.perf_counter()
        try:
            if self.dense:
                return self._stream_step(t, inbox, present)
            return self._unary_step(t, inbox, present, active)
        finally:
            self.rpc_seconds += time.perf_counter() - t0

    def _stream_step(self, t, inbox, present):
        n = self.n
        self.frames += n
        try:
            result = self.stream.step(inbox)
        except Exception as e:   # noqa: BLE001 -- a refused step: fail open, counted
            self._error(e)
            self.refused_frames += n
            self.unscored += n * (n - 1)
            return inbox, present, np.zeros((n, n), dtype=bool)
        return result.values, present, ~result.trusted

    def _unary_step(self, t, inbox, present, active):
        pb = import_tif().pb
        n, lay = self.n, self.layout
        shown = inbox.copy()
        flags = np.zeros((n, n), dtype=bool)
        before = self.shown_before
        for i in range(n):
            if not active[i]:
                continue
            frame = pb.Frame(step=t, own=inbox[i, i].tolist())
            senders = [j for j in range(n) if j != i and present[i, j]]
            for j in senders:
                frame.messages.add(sender=j, values=inbox[i, j].tolist())
            self.frames += 1
            try:
                response = self.client.filter(self.swarm, self.names[i], frame)
            except Exception as e:   # noqa: BLE001 -- a refused frame: fail open, counted
                self._error(e)
                self.refused_frames += 1
                self.unscored += len(senders)
                continue
            for v in response.verdicts:
                j = v.sender
                flags[i, j] = not v.trusted
                if v.withheld:
                    if before is not None and np.isfinite(before[i, j]).all():
                        shown[i, j] = before[i, j]
                elif len(v.values) == lay.size:
                    shown[i, j] = v.values
        self.shown_before = np.where(present[..., None], shown,
                                     before if before is not None else shown)
        return shown, present, flags

    # --- the adaptive attacker's probes ---------------------------------------------------------

    def probe(self, t, inbox, present, active):
        """Verdicts on a candidate swarm step without committing (score_only), for every
        active receiver whose frame is complete."""
        if self.prober is None:
            self.prober = _ScoreStream(self.address, self.swarm)
        tif = import_tif()
        pb = tif.pb
        n = self.n
        request = pb.StreamFilterRequest(swarm=self.swarm, reset=False, score_only=True)
        receivers = [i for i in range(n) if active[i] and present[i].all()]
        for i in receivers:
            af = request.frames.add(agent=self.names[i])
            af.frame.CopyFrom(tif.receiver_frame(t, inbox, i))
        flags = np.zeros((n, n), dtype=bool)
        try:
            response = self.prober.exchange(request)
        except Exception as e:   # noqa: BLE001
            self._error(e)
            return flags
        for i, result in zip(receivers, response.results):
            for v in result.verdicts:
                flags[i, v.sender] = not v.trusted
        return flags

    def flight_stats(self) -> Dict[str, Any]:
        return dict(frames=self.frames, refused_frames=self.refused_frames,
                    unscored_messages=self.unscored, rpc_errors=self.rpc_errors,
                    rpc_seconds=round(self.rpc_seconds, 3),
                    error_texts=dict(self.flight_errors.most_common(MAX_ERROR_TEXTS)))

    def close(self) -> None:
        if self.stream is not None:
            self.stream.close()
            self.stream = None
        if self.prober is not None:
            self.prober.close()
            self.prober = None


class _ScoreStream:
    """A bare StreamFilter stream on the generated stub (one request, one response)."""

    def __init__(self, address: str, swarm: str) -> None:
        from tif_trust._proto.tif.v1 import trust_service_pb2_grpc as pb_grpc
        self.channel = grpc.insecure_channel(address)
        self.stub = pb_grpc.TrustServiceStub(self.channel)
        self.swarm = swarm
        self.requests: "queue.Queue[Any]" = queue.Queue()
        self.responses = None

    def exchange(self, request: Any) -> Any:
        if self.responses is None:
            requests = self.requests

            def feed():
                while True:
                    r = requests.get()
                    if r is None:
                        return
                    yield r
            self.responses = self.stub.StreamFilter(feed(), metadata=[("x-tif-swarm",
                                                                       self.swarm)])
        self.requests.put(request)
        try:
            return next(self.responses)
        except (grpc.RpcError, StopIteration):
            self.responses = None
            self.requests = queue.Queue()
            raise

    def close(self) -> None:
        if self.responses is not None:
            self.requests.put(None)
            try:
                for _ in self.responses:
                    pass
            except grpc.RpcError:
                pass
        self.channel.close()
