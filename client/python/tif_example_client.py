#!/usr/bin/python3
"""An external simulator calling the TIF trust service from Python.

Fits one drone's detector on clean flights, then streams frames step by step and reads the
service's decisions: which peer messages it trusts, and what it recovered for the ones it did not.
The stubs come from the project's proto with protoc and grpc_python_plugin (the build writes them
to build/python; see client/python/README.md):

    PYTHONPATH=build/python client/python/tif_example_client.py --server 127.0.0.1:50051

The flights are a small stand-in for a simulator: three drones fly a straight line in a row at
constant speed with a little sensor noise. At step 60 of the test flight drone 2's message to
drone 0 is shifted by 4 m (a spoofed position); the service should not trust it.
"""
import argparse
import math
import random
import sys

import grpc
from tif.v1 import trust_service_pb2 as pb
from tif.v1 import trust_service_pb2_grpc as pb_grpc

NUM_DRONES = 3
STEPS = 100
DT = 0.1
SPOOF_STEP = 60


def flight(seed):
    """Positions and velocities [x, y, vx, vy] of every drone at every step of one flight."""
    rng = random.Random(seed)
    heading = rng.uniform(0, 2 * math.pi)
    speed = rng.uniform(0.8, 1.2)
    vx, vy = speed * math.cos(heading), speed * math.sin(heading)
    # Drones side by side, 2 m apart, across the direction of flight.
    across = (-math.sin(heading), math.cos(heading))
    steps = []
    for t in range(STEPS):
        states = []
        for i in range(NUM_DRONES):
            x = vx * t * DT + 2.0 * i * across[0] + rng.gauss(0, 0.02)
            y = vy * t * DT + 2.0 * i * across[1] + rng.gauss(0, 0.02)
            states.append([x, y, vx + rng.gauss(0, 0.02), vy + rng.gauss(0, 0.02)])
        steps.append(states)
    return steps


def frame_of(states, step, receiver=0, spoof=None):
    """What `receiver` holds at `step`: its own state and every peer's message."""
    frame = pb.Frame(step=step, own=states[receiver])
    for sender in range(NUM_DRONES):
        if sender == receiver:
            continue
        values = list(states[sender])
        if spoof is not None and sender == spoof:
            values[0] += 4.0
        frame.messages.add(sender=sender, values=values)
    return frame


def detector_spec():
    schema = pb.MessageSchema(message_size=4, spatial_dims=2, position_offset=0, velocity_offset=2,
                              dt=DT)
    # Everything else left to the service's defaults: the dynamics detector, a false-alarm
    # budget of 1%, recovery from the detector's track.
    return pb.DetectorSpec(schema=schema)


def fit_requests(swarm, agent, episodes):
    yield pb.FitRequest(header=pb.FitHeader(swarm=swarm, agent=agent, spec=detector_spec()))
    for episode in range(episodes):
        for step, states in enumerate(flight(seed=1000 + episode)):
            yield pb.FitRequest(frame=pb.BaselineFrame(episode=episode,
                                                       frame=frame_of(states, step)))


def stream_requests(swarm, agent, states_by_step):
    for step, states in enumerate(states_by_step):
        spoof = 2 if step == SPOOF_STEP else None
        yield pb.StreamFilterRequest(swarm=swarm, reset=(step == 0),
                                     frames=[pb.AgentFrame(agent=agent,
                                                           frame=frame_of(states, step,
                                                                          spoof=spoof))])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--server", required=True, help="host:port of tif-server (gRPC)")
    parser.add_argument("--token", default="", help="bearer token, if the server wants one")
    parser.add_argument("--swarm", default="python-example")
    parser.add_argument("--baseline_episodes", type=int, default=30)
    args = parser.parse_args()

    metadata = [("authorization", "Bearer " + args.token)] if args.token else []
    with grpc.insecure_channel(args.server) as channel:
        stub = pb_grpc.TrustServiceStub(channel)
        detector = stub.Fit(fit_requests(args.swarm, "drone_0", args.baseline_episodes),
                            metadata=metadata, timeout=120)
        print(f"fitted {detector.name}: {detector.baseline_vectors} baseline vectors, "
              f"{detector.feature_dimension} features, threshold {detector.threshold:.4f}")

        test_flight = flight(seed=99)
        untrusted_clean = 0
        spoof_verdict = None
        for response in stub.StreamFilter(stream_requests(args.swarm, "drone_0", test_flight),
                                          metadata=metadata, timeout=120):
            for result in response.results:
                for verdict in result.verdicts:
                    if result.step == SPOOF_STEP and verdict.sender == 2:
                        spoof_verdict = verdict
                    elif not verdict.trusted:
                        untrusted_clean += 1
        clean_messages = STEPS * (NUM_DRONES - 1) - 1
        print(f"clean messages not trusted: {untrusted_clean} of {clean_messages}")
        if spoof_verdict is None:
            print("error: no verdict for the spoofed message", file=sys.stderr)
            return 1
        sent_x = test_flight[SPOOF_STEP][2][0] + 4.0
        print(f"spoofed message at step {SPOOF_STEP}: trusted={spoof_verdict.trusted} "
              f"trust={spoof_verdict.trust:.3f} recovered={spoof_verdict.recovered} "
              f"x sent {sent_x:.2f} -> delivered {spoof_verdict.values[0]:.2f}")
        listed = stub.ListDetectors(pb.ListDetectorsRequest(swarm=args.swarm), metadata=metadata)
        print(f"detectors in swarm {args.swarm}: {[d.agent for d in listed.detectors]}")
        ok = (not spoof_verdict.trusted and spoof_verdict.recovered
              and abs(spoof_verdict.values[0] - test_flight[SPOOF_STEP][2][0]) < 1.0
              and untrusted_clean <= 0.15 * clean_messages)
        print("ok" if ok else "unexpected decisions")
        return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
