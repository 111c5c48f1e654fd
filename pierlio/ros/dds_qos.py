"""A ``QosProfile`` as the DDS QoS rmw_cyclonedds_cpp (Jazzy) gives its readers and writers.

rmw's create_readwrite_qos: KEEP_LAST(depth); RELIABLE with an infinite max blocking time, or BEST_EFFORT;
VOLATILE, or TRANSIENT_LOCAL with a durability service keeping the same history; automatic liveliness with
an infinite lease; no auto-dispose; USER_DATA ``typehash=...;``. Data representation is pinned to XCDR1, the
only one ROS 2's type supports speak (rmw_fastrtps pins it the same way).
"""

from __future__ import annotations

import importlib
from typing import Any

from pierlio.ros.cdds import DDS_INFINITY
from pierlio.ros.interface import Durability, QosProfile, Reliability

_UNLIMITED = -1  # DDS_LENGTH_UNLIMITED


def endpoint_qos(profile: QosProfile, user_data: bytes) -> Any:
    """The cyclonedds Qos of a reader or writer with ``profile``."""
    qos = importlib.import_module("cyclonedds.qos")
    policy = qos.Policy
    history = policy.History.KeepLast(profile.depth)
    policies = [
        history,
        policy.Liveliness.Automatic(lease_duration=DDS_INFINITY),
        policy.WriterDataLifecycle(autodispose=False),
        policy.DataRepresentation(use_cdrv0_representation=True),
        policy.Userdata(data=user_data),
    ]
    if profile.reliability is Reliability.RELIABLE:
        policies.append(policy.Reliability.Reliable(max_blocking_time=DDS_INFINITY))
    else:
        policies.append(policy.Reliability.BestEffort)
    if profile.durability is Durability.TRANSIENT_LOCAL:
        policies.append(policy.Durability.TransientLocal)
        policies.append(
            policy.DurabilityService(
                cleanup_delay=0,
                history=history,
                max_samples=_UNLIMITED,
                max_instances=_UNLIMITED,
                max_samples_per_instance=_UNLIMITED,
            )
        )
    else:
        policies.append(policy.Durability.Volatile)
    return qos.Qos(*policies)


def participant_qos(user_data: bytes) -> Any:
    qos = importlib.import_module("cyclonedds.qos")
    return qos.Qos(qos.Policy.Userdata(data=user_data))
