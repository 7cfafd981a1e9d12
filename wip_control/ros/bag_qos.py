"""rclpy glue shared by the recorder and the player: message classes and QoS conversion.

The bag modules describe QoS with :class:`wip_control.bag.metadata.QosProfile` (rmw policy
names, as stored in bags); this module converts to and from ``rclpy.qos.QoSProfile`` and applies
rosbag2's rules for choosing QoS from what publishers offer.
"""

from __future__ import annotations

from collections.abc import Sequence
import importlib

from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from wip_control.bag.metadata import BagError, QosTime
from wip_control.bag.metadata import QosProfile as BagQos
from wip_control.bag.msgdefs import parse_type_name


def import_message_type(type_name: str) -> type:
    """The Python class of ``pkg/msg/Type`` (raises ``BagError`` if it is not installed)."""
    parsed = parse_type_name(type_name)
    module_name = f'{parsed.package}.{parsed.namespace}'
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise BagError(f'message type {type_name}: cannot import {module_name} ({exc})') from None
    try:
        return getattr(module, parsed.name)  # type: ignore[no-any-return]
    except AttributeError:
        raise BagError(f'message type {type_name}: {module_name} has no {parsed.name}') from None


def _duration_to_bag(value: Duration) -> QosTime:
    return QosTime.from_nanoseconds(max(0, value.nanoseconds))


def qos_to_bag(profile: QoSProfile) -> BagQos:
    """Bag representation of an rclpy profile (e.g. a publisher's offered QoS)."""
    return BagQos(
        history=profile.history.name.lower(),
        depth=int(profile.depth),
        reliability=profile.reliability.name.lower(),
        durability=profile.durability.name.lower(),
        deadline=_duration_to_bag(profile.deadline),
        lifespan=_duration_to_bag(profile.lifespan),
        liveliness=profile.liveliness.name.lower(),
        liveliness_lease_duration=_duration_to_bag(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def qos_from_bag(profile: BagQos) -> QoSProfile:
    """rclpy profile for a stored one (``unknown``/``system_default`` history -> keep_last)."""
    history = HistoryPolicy[profile.history.upper()]
    if history not in (HistoryPolicy.KEEP_LAST, HistoryPolicy.KEEP_ALL):
        history = HistoryPolicy.KEEP_LAST

    def policy(enum: type, name: str):  # type: ignore[no-untyped-def]
        return enum.SYSTEM_DEFAULT if name == 'unknown' else enum[name.upper()]

    return QoSProfile(
        history=history,
        depth=max(1, profile.depth),
        reliability=policy(ReliabilityPolicy, profile.reliability),
        durability=policy(DurabilityPolicy, profile.durability),
        deadline=Duration(nanoseconds=profile.deadline.nanoseconds),
        lifespan=Duration(nanoseconds=profile.lifespan.nanoseconds),
        liveliness=policy(LivelinessPolicy, profile.liveliness),
        liveliness_lease_duration=Duration(
            nanoseconds=profile.liveliness_lease_duration.nanoseconds),
        avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions,
    )


def adapt_request_to_offers(offers: Sequence[BagQos], depth: int) -> QoSProfile:
    """Subscription QoS that matches every offer (rosbag2 ``adapt_request_to_offers``).

    Reliable only if every publisher offers reliable; transient-local only if every publisher
    offers it; keep-last ``depth``.
    """
    reliable = bool(offers) and all(o.reliability == 'reliable' for o in offers)
    latched = bool(offers) and all(o.durability == 'transient_local' for o in offers)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                    else DurabilityPolicy.VOLATILE))


def adapt_offer_to_recorded(recorded: Sequence[BagQos], depth: int) -> tuple[QoSProfile, str]:
    """Publisher QoS for replay (rosbag2 ``adapt_offer_to_recorded_offers``).

    If every recorded offer agrees on the compatibility policies (reliability, durability,
    deadline, liveliness and its lease), offer that profile with keep-last history; otherwise
    (or with no record) offer rosbag2's default, reliable volatile. ``depth`` replaces the
    history depth (rosbag2 uses 10; history does not affect matching).

    Returns
    -------
    tuple
        The profile and a note saying which rule applied.
    """
    if not recorded:
        return qos_from_bag(BagQos(depth=depth)), 'no recorded QoS: default reliable volatile'
    first = recorded[0]
    if all(q.compatibility_key() == first.compatibility_key() for q in recorded):
        chosen = BagQos(
            history='keep_last', depth=depth, reliability=first.reliability,
            durability=first.durability, deadline=first.deadline, lifespan=first.lifespan,
            liveliness=first.liveliness,
            liveliness_lease_duration=first.liveliness_lease_duration,
            avoid_ros_namespace_conventions=first.avoid_ros_namespace_conventions)
        return qos_from_bag(chosen), f'as recorded ({first.reliability}, {first.durability})'
    return qos_from_bag(BagQos(depth=depth)), ('recorded publishers disagree: default reliable '
                                               'volatile')
