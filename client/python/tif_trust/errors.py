"""Errors of the trust service as Python exceptions, with the server's google.rpc details."""
from __future__ import annotations

import datetime
from dataclasses import dataclass, field
from typing import List, Optional

import grpc

from tif_trust._proto.google.rpc import error_details_pb2, status_pb2

_DETAIL_TYPES = {
    "google.rpc.BadRequest": error_details_pb2.BadRequest,
    "google.rpc.ResourceInfo": error_details_pb2.ResourceInfo,
    "google.rpc.RetryInfo": error_details_pb2.RetryInfo,
    "google.rpc.QuotaFailure": error_details_pb2.QuotaFailure,
}


@dataclass(frozen=True)
class FieldViolation:
    """One field of the request that the server refused, by its path ("spec.kind")."""
    field: str
    description: str


@dataclass
class TrustError(Exception):
    """A call the service refused or could not answer.

    `code` is the gRPC status code; `details` the decoded google.rpc messages the server sent
    (BadRequest, ResourceInfo, RetryInfo, QuotaFailure), with shortcuts for the common ones.
    """
    code: grpc.StatusCode
    message: str
    details: List[object] = field(default_factory=list)

    def __post_init__(self) -> None:
        super().__init__(f"{self.code.name}: {self.message}")

    def __str__(self) -> str:
        return f"{self.code.name}: {self.message}"

    @property
    def field_violations(self) -> List[FieldViolation]:
        return [FieldViolation(v.field, v.description)
                for d in self.details if isinstance(d, error_details_pb2.BadRequest)
                for v in d.field_violations]

    @property
    def resource_name(self) -> Optional[str]:
        for d in self.details:
            if isinstance(d, error_details_pb2.ResourceInfo):
                return str(d.resource_name)
        return None

    @property
    def retry_delay(self) -> Optional[datetime.timedelta]:
        for d in self.details:
            if isinstance(d, error_details_pb2.RetryInfo):
                return datetime.timedelta(seconds=d.retry_delay.seconds,
                                          microseconds=d.retry_delay.nanos // 1000)
        return None


def from_rpc_error(error: grpc.RpcError) -> TrustError:
    """The TrustError of a failed call, its details read from grpc-status-details-bin."""
    code: grpc.StatusCode = error.code() if hasattr(error, "code") else grpc.StatusCode.UNKNOWN
    message: str = error.details() if hasattr(error, "details") else str(error)
    details: List[object] = []
    trailing = error.trailing_metadata() if hasattr(error, "trailing_metadata") else None
    for key, value in trailing or ():
        if key != "grpc-status-details-bin":
            continue
        status = status_pb2.Status.FromString(value)
        for any_detail in status.details:
            type_name = any_detail.type_url.rsplit("/", 1)[-1]
            detail_type = _DETAIL_TYPES.get(type_name)
            if detail_type is not None:
                decoded = detail_type()
                any_detail.Unpack(decoded)
                details.append(decoded)
    return TrustError(code, message or "", details)
