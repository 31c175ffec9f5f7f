"""The trust service from Python: a client for tif-server's gRPC API (tif.v1.TrustService)."""
from __future__ import annotations

import enum
import os
import queue
import time
from dataclasses import dataclass
from typing import (Callable, Dict, Iterable, Iterator, List, Optional, Protocol, Sequence,
                    Tuple, TypeVar, Union, cast)

import grpc
import numpy as np
import numpy.typing as npt

from tif_trust._proto.tif.v1 import trust_service_pb2 as pb
from tif_trust._proto.tif.v1 import trust_service_pb2_grpc as pb_grpc
from tif_trust.errors import TrustError, from_rpc_error

Array = npt.NDArray[np.float64]
T = TypeVar("T")

# Every call carries its swarm in this header, so an L7 proxy in front of several replicas keeps
# a swarm's agents on one replica (the same header as the C++ client's).
SWARM_ROUTING_HEADER = "x-tif-swarm"


Metadata = List[Tuple[str, str]]


class _Stub(Protocol):
    """The generated stub's methods as this client calls them (the generated gRPC module has no
    type information)."""
    def Fit(self, requests: Iterator[pb.FitRequest], metadata: Metadata,
            timeout: Optional[float]) -> pb.Detector: ...
    def Score(self, request: pb.ScoreRequest, metadata: Metadata,
              timeout: Optional[float]) -> pb.ScoreResponse: ...
    def Filter(self, request: pb.FilterRequest, metadata: Metadata,
               timeout: Optional[float]) -> pb.FilterResponse: ...
    def StreamFilter(self, requests: Iterator[pb.StreamFilterRequest], metadata: Metadata,
                     timeout: Optional[float]) -> Iterator[pb.StreamFilterResponse]: ...
    def GetDetector(self, request: pb.GetDetectorRequest, metadata: Metadata,
                    timeout: Optional[float]) -> pb.Detector: ...
    def ListDetectors(self, request: pb.ListDetectorsRequest, metadata: Metadata,
                      timeout: Optional[float]) -> pb.ListDetectorsResponse: ...
    def DeleteDetector(self, request: pb.DeleteDetectorRequest, metadata: Metadata,
                       timeout: Optional[float]) -> pb.DeleteDetectorResponse: ...
    def ResetAgent(self, request: pb.ResetAgentRequest, metadata: Metadata,
                   timeout: Optional[float]) -> pb.ResetAgentResponse: ...


@dataclass(frozen=True)
class TlsConfig:
    """TLS to the server: `ca_file` to verify it (None: the system's roots); `cert_file` and
    `key_file` for mutual TLS; `server_name` when the certificate names another host than the
    address (a test certificate for "localhost" reached at 127.0.0.1)."""
    ca_file: Optional[str] = None
    cert_file: Optional[str] = None
    key_file: Optional[str] = None
    server_name: Optional[str] = None


@dataclass(frozen=True)
class RetryPolicy:
    """Calls failing with UNAVAILABLE (a restart, a replica rescheduled) are retried after
    exponentially growing pauses, `max_attempts` in all."""
    max_attempts: int = 5
    initial_backoff_s: float = 0.1
    multiplier: float = 2.0
    max_backoff_s: float = 3.0


class _Layout(enum.Enum):
    FROM_DIMS = "derived from spatial_dims"


# detector_spec's default for the message layout: [position (d values), velocity (d values)]
# for d = spatial_dims, as the C++ client's SwarmDetectorSpec (client/trust_client.h) makes it.
FROM_DIMS = _Layout.FROM_DIMS


def detector_spec(message_size: Union[int, _Layout] = FROM_DIMS,
                  position_offset: Optional[int] = 0,
                  velocity_offset: Union[int, None, _Layout] = FROM_DIMS, spatial_dims: int = 2,
                  dt: float = 0.1, **fields: object) -> pb.DetectorSpec:
    """A DetectorSpec for messages laid out as [position..., velocity...]; every other field
    (kind, false_alarm_budget, recovery, ...) as keyword arguments, the service's defaults
    otherwise (the dynamics detector, a 1% false-alarm budget, recovery from its track).

    By default the layout follows `spatial_dims` (d): `message_size` 2d and `velocity_offset` d,
    so [x, y, vx, vy] in 2D and [x, y, z, vx, vy, vz] in 3D. An offset of None leaves that block
    out of the schema (a message without velocity)."""
    if spatial_dims not in (2, 3):
        raise ValueError(f"spatial_dims is {spatial_dims}, expected 2 or 3")
    if message_size is FROM_DIMS:
        message_size = 2 * spatial_dims
    if velocity_offset is FROM_DIMS:
        velocity_offset = spatial_dims
    assert not isinstance(message_size, _Layout) and not isinstance(velocity_offset, _Layout)
    schema = pb.MessageSchema(message_size=message_size, spatial_dims=spatial_dims, dt=dt)
    if position_offset is not None:
        schema.position_offset = position_offset
    if velocity_offset is not None:
        schema.velocity_offset = velocity_offset
    return pb.DetectorSpec(schema=schema, **fields)  # type: ignore[arg-type]


def resolve_token(token: Optional[str] = None, token_file: Optional[str] = None) -> str:
    """The bearer token, by the rule the C++ clients follow too (common/channel_security.h):
    what the caller gave explicitly, `token` or the first line of `token_file` (not both),
    else the TIF_TOKEN environment variable, else none (""). The explicit argument wins because
    it is meant for this client, while TIF_TOKEN is inherited (a shell profile, a container's
    environment) and may be stale or another swarm's; letting it override an argument would
    turn the argument into a silent no-op that fails later as UNAUTHENTICATED. An empty string
    counts as not given, as an empty flag does in C++."""
    if token and token_file:
        raise ValueError("give token or token_file, not both")
    if token:
        return token
    if token_file:
        with open(token_file, encoding="utf-8") as f:
            line = f.readline().strip()
        if not line:
            raise ValueError(f"token file '{token_file}' is empty")
        return line
    return os.environ.get("TIF_TOKEN", "")


def receiver_frame(step: int, inbox: Array, receiver: int,
                   own: Optional[Array] = None) -> pb.Frame:
    """What agent `receiver` holds at `step`, from a swarm step's inbox array of shape
    (n_agents, n_agents, message_size): inbox[i, j] is what agent i received from agent j, and
    the diagonal is each agent's own state (or `own`, one row per agent, when given). A row of
    NaN is a message that did not arrive (a lost packet, a sender that left): the frame lacks
    it, senders keep their indices, and the service reports that sender in `absent` (predicted
    while it was heard within the last 30 steps). A NaN own row is sent as no own state."""
    n = inbox.shape[0]
    own_row = inbox[receiver, receiver] if own is None else own[receiver]
    frame = pb.Frame(step=step, own=[] if np.isnan(own_row).all() else own_row.tolist())
    for j in range(n):
        if j != receiver and not np.isnan(inbox[receiver, j]).all():
            frame.messages.add(sender=j, values=inbox[receiver, j].tolist())
    return frame


def receivers_present(inbox: Array, own: Optional[Array] = None) -> npt.NDArray[np.bool_]:
    """Which agents of a swarm step have anything to send: agent i does unless its whole row
    inbox[i] (and own[i]) is NaN, an agent that has left the episode (a PettingZoo agent after
    its termination)."""
    present = ~np.isnan(inbox).all(axis=(1, 2))
    if own is not None:
        present |= ~np.isnan(np.asarray(own, dtype=np.float64)).all(axis=1)
    return cast(npt.NDArray[np.bool_], present)


def _check_inbox(inbox: Array) -> Array:
    a = np.asarray(inbox, dtype=np.float64)
    if a.ndim != 3 or a.shape[0] != a.shape[1]:
        raise ValueError(f"a swarm step is an array of shape (n_agents, n_agents, message_size); "
                         f"got shape {a.shape}")
    return a


@dataclass
class StepResult:
    """The service's decisions for one swarm step; [i, j] is about what agent i got from j (the
    diagonal, an agent's own state, is always trusted).

    `values` is what to feed the policy: trusted messages as received, untrusted ones as the
    service recovered them; a withheld message (untrusted, nothing to recover from) shows what
    was shown for that sender the step before, or the received message at a sender's first step
    (the C++ client's rule). `missing[i, j]`: nothing came from j (a NaN row of the inbox); its
    `values` are the service's prediction of j (NaN once j has been silent too long).
    `condition_scale[i]`: how much receiver i's detector widened its gates for a change of
    conditions (1 in the baseline's conditions). `sent[i]`: receiver i's frame went to the
    service; a receiver with nothing (an all-NaN row, an agent that left) sends none, and its
    row shows the inbox's NaN values with nothing trusted."""
    step: int
    values: Array
    trusted: npt.NDArray[np.bool_]
    trust: Array
    score: Array
    recovered: npt.NDArray[np.bool_]
    withheld: npt.NDArray[np.bool_]
    response: pb.StreamFilterResponse
    missing: npt.NDArray[np.bool_]
    condition_scale: Array
    sent: npt.NDArray[np.bool_]


class SwarmStream:
    """A StreamFilter stream for one swarm: one call of `step` per swarm step, answered in
    order. A context manager; `reset()` starts a new episode (the next step is step 0 again and
    the agents' histories are cleared). Not thread-safe: one stream per simulation loop."""

    def __init__(self, client: "TrustClient", swarm: str, agents: Optional[Sequence[str]],
                 score_only: bool, timeout: Optional[float]) -> None:
        self._client = client
        self._swarm = swarm
        self._agents = list(agents) if agents is not None else None
        self._score_only = score_only
        self._timeout = timeout
        self._step = 0
        self._shown: Optional[Array] = None
        self._requests: "queue.Queue[Optional[pb.StreamFilterRequest]]" = queue.Queue()
        self._responses: Optional[Iterator[pb.StreamFilterResponse]] = None

    def __enter__(self) -> "SwarmStream":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _open(self) -> None:
        requests = self._requests

        def feed() -> Iterator[pb.StreamFilterRequest]:
            while True:
                request = requests.get()
                if request is None:
                    return
                yield request

        self._responses = self._client._stub.StreamFilter(
            feed(), metadata=self._client._metadata(self._swarm), timeout=self._timeout)

    def close(self) -> None:
        """Half-closes the stream and waits for the server to finish it."""
        if self._responses is not None:
            self._requests.put(None)
            try:
                for _ in self._responses:
                    pass
            except grpc.RpcError:
                pass
        self._responses = None
        self._requests = queue.Queue()

    def reset(self) -> None:
        self._step = 0

    def agent_names(self, n: int) -> List[str]:
        if self._agents is None:
            return [f"drone_{i}" for i in range(n)]
        if len(self._agents) != n:
            raise ValueError(f"the stream was opened for {len(self._agents)} agents, the step "
                             f"has {n}")
        return self._agents

    def request_for(self, inbox: Array, own: Optional[Array] = None) -> pb.StreamFilterRequest:
        """The StreamFilterRequest of the next step (what `step` sends): one frame for each
        agent with anything to send (`receivers_present`), senders by their index in the
        stream's agents."""
        n = inbox.shape[0]
        names = self.agent_names(n)
        request = pb.StreamFilterRequest(swarm=self._swarm, reset=self._step == 0,
                                         score_only=self._score_only)
        present = receivers_present(inbox, own)
        for i in range(n):
            if present[i]:
                af = request.frames.add(agent=names[i])
                af.frame.CopyFrom(receiver_frame(self._step, inbox, i, own))
        return request

    def step(self, inbox: Array, own: Optional[Array] = None) -> StepResult:
        """Sends one swarm step and returns the decisions (TrustError if the server refuses).
        A step in which no agent has anything to send is not sent."""
        inbox = _check_inbox(inbox)
        request = self.request_for(inbox, own)
        if len(request.frames) == 0:
            response = pb.StreamFilterResponse()
        else:
            response = self._client._with_retries(lambda: self._exchange(request))
        result = self._decode(inbox, request, response)
        self._step += 1
        return result

    def _exchange(self, request: pb.StreamFilterRequest) -> pb.StreamFilterResponse:
        if self._responses is None:
            self._open()
        assert self._responses is not None
        self._requests.put(request)
        try:
            return next(self._responses)
        except StopIteration:
            self._responses = None
            raise TrustError(grpc.StatusCode.INTERNAL, "the server ended the stream early")
        except grpc.RpcError:
            self._responses = None  # a failed stream is finished; a retry opens a new one
            self._requests = queue.Queue()
            raise

    def _decode(self, inbox: Array, request: pb.StreamFilterRequest,
                response: pb.StreamFilterResponse) -> StepResult:
        n, _, size = inbox.shape
        if len(response.results) != len(request.frames):
            raise TrustError(grpc.StatusCode.INTERNAL,
                             f"the service answered for {len(response.results)} agents, "
                             f"{len(request.frames)} were sent")
        index = {name: i for i, name in enumerate(self.agent_names(n))}
        values = inbox.copy()
        sent = np.zeros(n, dtype=bool)
        trusted = np.zeros((n, n), dtype=bool)
        trust = np.full((n, n), np.nan)
        score = np.full((n, n), np.nan)
        recovered = np.zeros((n, n), dtype=bool)
        withheld = np.zeros((n, n), dtype=bool)
        missing = np.zeros((n, n), dtype=bool)
        condition_scale = np.ones(n)
        if self._step == 0 or self._shown is None or self._shown.shape != inbox.shape:
            self._shown = None
        shown = self._shown
        for frame, result in zip(request.frames, response.results):
            # Keyed by the agent's name: the answer is about the agent it names.
            if result.agent and result.agent != frame.agent:
                raise TrustError(grpc.StatusCode.INTERNAL,
                                 f"the service answered for '{result.agent}' where "
                                 f"'{frame.agent}' was sent")
            i = index[frame.agent]
            sent[i] = True
            trusted[i] = True
            condition_scale[i] = result.condition_scale or 1.0
            for v in result.absent:
                missing[i, v.sender] = True
                recovered[i, v.sender] = v.recovered
                if not self._score_only and len(v.values) == size:
                    values[i, v.sender] = v.values
            for v in result.verdicts:
                j = v.sender
                trusted[i, j] = v.trusted
                trust[i, j] = v.trust
                score[i, j] = v.score
                recovered[i, j] = v.recovered
                withheld[i, j] = v.withheld
                if self._score_only:
                    continue
                if not v.withheld:
                    if len(v.values) != size:
                        raise TrustError(grpc.StatusCode.INTERNAL,
                                         "the service returned a malformed verdict")
                    values[i, j] = v.values
                elif shown is not None:
                    values[i, j] = shown[i, j]
        self._shown = values.copy()
        return StepResult(self._step, values, trusted, trust, score, recovered, withheld,
                          response, missing, condition_scale, sent)


class TrustClient:
    """A client of tif-server's gRPC API.

    `address` is host:port. Plaintext unless `tls` is given. The bearer token is `token` or
    the first line of `token_file` (give one), else the TIF_TOKEN environment variable, else
    none (`resolve_token`).
    `timeout` is each unary call's deadline in seconds (streams: `stream_timeout`). Calls failing
    with UNAVAILABLE are retried per `retry`; every other failure raises TrustError with the
    gRPC code and the server's error details."""

    def __init__(self, address: str, *, tls: Optional[TlsConfig] = None,
                 token: Optional[str] = None, token_file: Optional[str] = None,
                 timeout: float = 30.0, stream_timeout: Optional[float] = None,
                 retry: RetryPolicy = RetryPolicy()) -> None:
        self._token = resolve_token(token, token_file)
        self._timeout = timeout
        self._stream_timeout = stream_timeout
        self._retry = retry
        self.retries = 0
        options: List[Tuple[str, Union[str, int]]] = [
            ("grpc.max_receive_message_length", 64 << 20)]
        if tls is None:
            self._channel = grpc.insecure_channel(address, options=options)
        else:
            def read(path: Optional[str]) -> Optional[bytes]:
                if path is None:
                    return None
                with open(path, "rb") as f:
                    return f.read()
            if (tls.cert_file is None) != (tls.key_file is None):
                raise ValueError("mutual TLS needs both cert_file and key_file")
            credentials = grpc.ssl_channel_credentials(
                root_certificates=read(tls.ca_file), private_key=read(tls.key_file),
                certificate_chain=read(tls.cert_file))
            if tls.server_name:
                options.append(("grpc.ssl_target_name_override", tls.server_name))
            self._channel = grpc.secure_channel(address, credentials, options=options)
        self._stub = cast(_Stub, pb_grpc.TrustServiceStub(self._channel))  # type: ignore[no-untyped-call]

    def __enter__(self) -> "TrustClient":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._channel.close()

    def _metadata(self, swarm: str) -> List[Tuple[str, str]]:
        md = [(SWARM_ROUTING_HEADER, swarm)]
        if self._token:
            md.append(("authorization", "Bearer " + self._token))
        return md

    def _with_retries(self, call: Callable[[], T]) -> T:
        pause = self._retry.initial_backoff_s
        for attempt in range(1, self._retry.max_attempts + 1):
            try:
                return call()
            except grpc.RpcError as e:
                error = from_rpc_error(e)
                if error.code != grpc.StatusCode.UNAVAILABLE or \
                        attempt == self._retry.max_attempts:
                    raise error from None
            self.retries += 1
            time.sleep(pause)
            pause = min(pause * self._retry.multiplier, self._retry.max_backoff_s)
        raise AssertionError("unreachable")

    # --- Fit ---------------------------------------------------------------------------------

    def fit_frames(self, swarm: str, agent: str, spec: pb.DetectorSpec,
                   episodes: Iterable[Iterable[pb.Frame]],
                   calibration: Iterable[Iterable[pb.Frame]] = ()) -> pb.Detector:
        """Fits `agent`'s detector on baseline episodes of Frames (what the agent received at
        each step of clean flights); `calibration` episodes only set the threshold. Returns
        the fitted Detector once it is fitted and stored."""
        episode_list = [list(e) for e in episodes]
        calibration_list = [list(e) for e in calibration]

        def requests() -> Iterator[pb.FitRequest]:
            yield pb.FitRequest(header=pb.FitHeader(swarm=swarm, agent=agent, spec=spec))
            for flag, group in ((False, episode_list), (True, calibration_list)):
                for e, frames in enumerate(group):
                    for frame in frames:
                        yield pb.FitRequest(frame=pb.BaselineFrame(episode=e, frame=frame,
                                                                   calibration=flag))

        return self._with_retries(lambda: self._stub.Fit(
            requests(), metadata=self._metadata(swarm), timeout=self._stream_timeout))

    def fit(self, swarm: str, agent: str, receiver: int, episodes: Sequence[Array],
            spec: Optional[pb.DetectorSpec] = None,
            calibration: Sequence[Array] = ()) -> pb.Detector:
        """Fits one agent from whole-swarm recordings: each episode an array of shape
        (steps, n_agents, n_agents, message_size) of swarm steps (see `SwarmStream.step`), of
        which agent `receiver`'s view is used."""
        def frames(recording: Array) -> List[pb.Frame]:
            r = np.asarray(recording, dtype=np.float64)
            if r.ndim != 4:
                raise ValueError("an episode is an array of shape (steps, n_agents, n_agents, "
                                 f"message_size); got shape {r.shape}")
            return [receiver_frame(t, r[t], receiver) for t in range(r.shape[0])]
        return self.fit_frames(swarm, agent, spec or detector_spec(),
                               [frames(e) for e in episodes], [frames(e) for e in calibration])

    def fit_swarm(self, swarm: str, episodes: Sequence[Array],
                  spec: Optional[pb.DetectorSpec] = None,
                  agents: Optional[Sequence[str]] = None,
                  calibration: Sequence[Array] = ()) -> List[pb.Detector]:
        """Fits every agent of a swarm (named `agents`, by default drone_0, drone_1, ...)."""
        n = np.asarray(episodes[0]).shape[1]
        names = list(agents) if agents is not None else [f"drone_{i}" for i in range(n)]
        return [self.fit(swarm, names[i], i, episodes, spec, calibration) for i in range(n)]

    # --- Filtering ---------------------------------------------------------------------------

    def stream(self, swarm: str, agents: Optional[Sequence[str]] = None,
               score_only: bool = False) -> SwarmStream:
        """A filter stream for a swarm whose agents are `agents` (default drone_0, ...)."""
        return SwarmStream(self, swarm, agents, score_only, self._stream_timeout)

    def score(self, swarm: str, agent: str, frame: pb.Frame) -> pb.ScoreResponse:
        """Verdicts for one frame, without recovery and without changing state."""
        return self._with_retries(lambda: self._stub.Score(
            pb.ScoreRequest(swarm=swarm, agent=agent, frame=frame),
            metadata=self._metadata(swarm), timeout=self._timeout))

    def filter(self, swarm: str, agent: str, frame: pb.Frame) -> pb.FilterResponse:
        """Verdicts and recovered values for one frame, committed to the agent's state."""
        return self._with_retries(lambda: self._stub.Filter(
            pb.FilterRequest(swarm=swarm, agent=agent, frame=frame),
            metadata=self._metadata(swarm), timeout=self._timeout))

    # --- Detectors ---------------------------------------------------------------------------

    @staticmethod
    def _swarm_of(name: str) -> str:
        parts = name.split("/")
        return parts[1] if len(parts) >= 2 else ""

    def get_detector(self, name: str) -> pb.Detector:
        """The detector named "swarms/{swarm}/agents/{agent}"."""
        return self._with_retries(lambda: self._stub.GetDetector(
            pb.GetDetectorRequest(name=name), metadata=self._metadata(self._swarm_of(name)),
            timeout=self._timeout))

    def delete_detector(self, name: str) -> None:
        self._with_retries(lambda: self._stub.DeleteDetector(
            pb.DeleteDetectorRequest(name=name), metadata=self._metadata(self._swarm_of(name)),
            timeout=self._timeout))

    def reset_agent(self, name: str) -> None:
        """Starts a new episode for the agent: clears its temporal references and histories."""
        self._with_retries(lambda: self._stub.ResetAgent(
            pb.ResetAgentRequest(name=name), metadata=self._metadata(self._swarm_of(name)),
            timeout=self._timeout))

    def list_detector_pages(self, parent: str = "",
                            page_size: int = 0) -> Iterator[pb.ListDetectorsResponse]:
        """Every page of ListDetectors under `parent` ("swarms/{swarm}"; empty: every swarm,
        which needs the operator token)."""
        token = ""
        while True:
            request = pb.ListDetectorsRequest(parent=parent, page_size=page_size,
                                              page_token=token)
            page: pb.ListDetectorsResponse = self._with_retries(
                lambda: self._stub.ListDetectors(
                    request, metadata=self._metadata(self._swarm_of(parent)),
                    timeout=self._timeout))
            yield page
            token = page.next_page_token
            if not token:
                return

    def list_detectors(self, parent: str = "", page_size: int = 0) -> Iterator[pb.Detector]:
        """Every detector under `parent`, fetched a page at a time as the iteration goes."""
        for page in self.list_detector_pages(parent, page_size):
            yield from page.detectors

    def detector_names(self, parent: str = "") -> Dict[str, int]:
        """Every detector's name under `parent` and its generation."""
        return {d.name: d.generation for d in self.list_detectors(parent)}
