"""tif_trust: the TIF trust service (tif-server) from Python.

    from tif_trust import TrustClient, detector_spec
    with TrustClient("127.0.0.1:50051") as client:
        client.fit_swarm("alpha", clean_episodes, detector_spec())
        with client.stream("alpha") as stream:
            result = stream.step(inbox)   # (n, n, message_size): inbox[i, j] from j to i
            policy_input = result.values  # untrusted messages replaced by recovered ones

See client/python/README.md.
"""
from tif_trust.adapter import TrustFilteredEnv
from tif_trust.client import (FROM_DIMS, RetryPolicy, StepResult, SwarmStream, TlsConfig,
                              TrustClient, detector_spec, receiver_frame, receivers_present,
                              resolve_token)
from tif_trust.errors import FieldViolation, TrustError
from tif_trust._proto.tif.v1 import trust_service_pb2 as pb

__all__ = ["TrustClient", "SwarmStream", "StepResult", "TlsConfig", "RetryPolicy",
           "TrustError", "FieldViolation", "TrustFilteredEnv", "detector_spec",
           "receiver_frame", "receivers_present", "resolve_token", "FROM_DIMS", "pb"]
__version__ = "1.0.0"
