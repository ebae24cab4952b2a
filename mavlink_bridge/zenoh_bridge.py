"""Motion-capture positions over zenoh: the only module of the project that imports ``zenoh``.

A Vicon-like feed (seed 002 §V: "the 3D position of the ball ... at a rate of 120 Hz") travels
from the vehicle side (``plant_sitl``'s ball simulation, or a mocap bridge) to the companion
over eclipse-zenoh, beside — never instead of — the MAVLink link. The vehicle's safety never
depends on it: :meth:`MocapPublisher.publish` never raises and a session that fails to open is
reported to the caller (:func:`open_publisher_or_none` logs and returns None).

Key expressions (``/``-separated chunks, one object per chunk so ``mocap/*/position_ned``
selects every object):

* ``mocap/<object>/position_ned`` — the measured (noisy) position, what a controller may use;
* ``sim_truth/<object>/position_ned`` — the simulator's ground truth, for scoring only.

Payload: 36 bytes, little-endian ``struct`` format ``<ddddI``: ``time_s`` (float64, the
publisher's clock — simulated time in SITL), ``north_m``, ``east_m``, ``down_m`` (float64, NED),
``sequence`` (uint32, the sample's index on the publisher's fixed-rate grid, so
``sequence / rate_hz`` is its nominal time). Encoding ``application/octet-stream;mocap_position_ned_v1``.
A payload of another length or with a non-finite number is counted as a decoding error and
dropped.

Sessions are zenoh peers with multicast and gossip scouting off and only explicit endpoints
(``tcp/127.0.0.1:<port>`` unless ``allow_remote``), so nothing leaves the machine in tests
(zenoh's default peer listens on every interface and scouts 224.0.0.224).
"""

from __future__ import annotations

import bisect
import json
import logging
import math
import re
import struct
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import zenoh

from mavlink_bridge.errors import BridgeError
from mavlink_bridge.types import Vec3

log = logging.getLogger(__name__)

MOCAP_PREFIX = "mocap"
TRUTH_PREFIX = "sim_truth"
POSITION_SUFFIX = "position_ned"
PAYLOAD = struct.Struct("<ddddI")
ENCODING_SCHEMA = "mocap_position_ned_v1"
_OBJECT_RE = re.compile(r"[a-z0-9_]{1,32}")
_LOOPBACK_RE = re.compile(r"tcp/(127\.0\.0\.1|localhost|\[::1\]):(\d{1,5})")
_ENDPOINT_RE = re.compile(r"(tcp|udp|tls|quic)/[^/\s]+:(\d{1,5})")
_QUEUE = "data_high"  # the publishers' priority (Priority.DATA_HIGH)
QUEUE_BATCHES = 16


class ZenohBridgeError(BridgeError):
    """A zenoh session could not be opened, or an endpoint or key is invalid (set-up time)."""


@dataclass(frozen=True, slots=True)
class MocapSample:
    """One motion-capture position: publisher time, NED position and grid index."""

    time_s: float
    position_ned_m: Vec3
    sequence: int


def position_key(object_name: str, *, truth: bool = False) -> str:
    """``mocap/<object>/position_ned`` (or ``sim_truth/...`` for the simulator's ground truth)."""
    if _OBJECT_RE.fullmatch(object_name) is None:
        raise ZenohBridgeError(f"object name {object_name!r} must be 1..32 of a-z, 0-9, _ (one key chunk)")
    return f"{TRUTH_PREFIX if truth else MOCAP_PREFIX}/{object_name}/{POSITION_SUFFIX}"


def encode_sample(sample: MocapSample) -> bytes:
    """The 36-byte payload of a sample."""
    n, e, d = sample.position_ned_m
    return PAYLOAD.pack(sample.time_s, n, e, d, sample.sequence & 0xFFFFFFFF)


def decode_sample(data: bytes) -> MocapSample:
    """Parse a payload; raises ValueError on a wrong length or a non-finite number."""
    if len(data) != PAYLOAD.size:
        raise ValueError(f"mocap payload has {len(data)} bytes, expected {PAYLOAD.size}")
    t, n, e, d, seq = PAYLOAD.unpack(data)
    if not all(math.isfinite(x) for x in (t, n, e, d)):
        raise ValueError("mocap payload holds a non-finite number")
    return MocapSample(t, (n, e, d), seq)


@dataclass(frozen=True, slots=True)
class ZenohEndpoints:
    """Where a session listens and what it connects to (zenoh locators such as ``tcp/127.0.0.1:7447``).

    Only loopback TCP endpoints are accepted unless ``allow_remote`` is set.
    """

    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    allow_remote: bool = False

    def __post_init__(self) -> None:
        if not self.listen and not self.connect:
            raise ZenohBridgeError("a zenoh session needs at least one listen or connect endpoint")
        for endpoint in (*self.listen, *self.connect):
            pattern = _ENDPOINT_RE if self.allow_remote else _LOOPBACK_RE
            match = pattern.fullmatch(endpoint)
            if match is None:
                want = "PROTO/HOST:PORT" if self.allow_remote else "tcp/127.0.0.1:PORT (loopback only)"
                raise ZenohBridgeError(f"zenoh endpoint {endpoint!r} is not {want}")
            if not 0 <= int(match.group(2)) <= 65535:
                raise ZenohBridgeError(f"zenoh endpoint {endpoint!r}: port out of range")

    @classmethod
    def listen_on(cls, port: int) -> ZenohEndpoints:
        """Listen on ``tcp/127.0.0.1:port``."""
        return cls(listen=(f"tcp/127.0.0.1:{int(port)}",))

    @classmethod
    def connect_to(cls, port: int) -> ZenohEndpoints:
        """Connect to ``tcp/127.0.0.1:port`` (zenoh retries in the background until it is there)."""
        return cls(connect=(f"tcp/127.0.0.1:{int(port)}",))


def _open_session(endpoints: ZenohEndpoints) -> Any:
    config = zenoh.Config()
    try:
        config.insert_json5("mode", '"peer"')
        config.insert_json5("scouting/multicast/enabled", "false")
        config.insert_json5("scouting/gossip/enabled", "false")
        config.insert_json5("listen/endpoints", json.dumps(list(endpoints.listen)))
        config.insert_json5("connect/endpoints", json.dumps(list(endpoints.connect)))
        # The default 2-batch queue drops express samples when a burst (a lockstep step's 3 samples on 2
        # keys) meets a busy CPU; 16 absorbs that without letting DROP ever block the publisher for long.
        config.insert_json5(f"transport/link/tx/queue/size/{_QUEUE}", str(QUEUE_BATCHES))
        return zenoh.open(config)
    except Exception as exc:  # zenoh.ZError and anything the binding raises
        raise ZenohBridgeError(f"zenoh session on {endpoints} could not be opened: {exc}") from exc


class MocapPublisher:
    """The vehicle side: one zenoh session, one publisher per key, ``publish`` never raises.

    Samples go out ``express`` (no batching) with ``CongestionControl.DROP``: a slow or absent
    subscriber must never block the simulation or the vehicle loop.
    """

    def __init__(self, endpoints: ZenohEndpoints) -> None:
        self.endpoints = endpoints
        self._session = _open_session(endpoints)
        self._publishers: dict[str, Any] = {}
        self._encoding = zenoh.Encoding.APPLICATION_OCTET_STREAM.with_schema(ENCODING_SCHEMA)
        self.published = 0
        self.errors = 0

    def publish(self, key: str, sample: MocapSample) -> bool:
        """Put one sample on ``key``; False (counted) if it could not be sent."""
        return self.publish_payload(key, encode_sample(sample))

    def publish_payload(self, key: str, payload: bytes) -> bool:
        """Put raw bytes on ``key`` (another encoder's payload, or a malformed one in tests); never raises."""
        try:
            pub = self._publishers.get(key)
            if pub is None:
                pub = self._session.declare_publisher(
                    key,
                    encoding=self._encoding,
                    congestion_control=zenoh.CongestionControl.DROP,
                    priority=zenoh.Priority.DATA_HIGH,
                    express=True,
                )
                self._publishers[key] = pub
            pub.put(payload)
        except Exception:  # never into the caller's loop
            self.errors += 1
            if self.errors == 1:
                log.warning("zenoh publish on %s failed (counting further failures)", key, exc_info=True)
            return False
        self.published += 1
        return True

    def close(self) -> None:
        """Undeclare and close the session (idempotent)."""
        try:
            self._session.close()
        except Exception:  # closing must not raise either
            log.debug("zenoh session close failed", exc_info=True)


def open_publisher_or_none(endpoints: ZenohEndpoints) -> MocapPublisher | None:
    """A publisher, or None with a logged warning when the session cannot be opened."""
    try:
        return MocapPublisher(endpoints)
    except ZenohBridgeError as exc:
        log.warning("motion-capture feed disabled: %s", exc)
        return None


@dataclass(slots=True)
class SubscriberCounters:
    """What the subscriber received and refused."""

    received: int = 0
    decode_errors: int = 0
    duplicates: int = 0
    overflowed: int = 0
    late: int = 0


class _Feed:
    """Samples of one key, kept sorted by time; ``taken`` marks those already handed out."""

    def __init__(self) -> None:
        self.times: list[float] = []
        self.samples: list[MocapSample] = []
        self.taken = 0
        self.sequences: set[int] = set()


class MocapSubscriber:
    """The companion side: buffers samples of some keys, ordered by the publisher's time stamp.

    Zenoh delivers on its own thread; the control loop reads with :meth:`take` (every new sample
    stamped at or before a time, in time order) or :meth:`latest`, both non-blocking and never
    raising. In lockstep the loop may reach simulated time ``t`` before the samples stamped
    ``<= t`` have crossed the socket; :meth:`wait_for_time` bounds that wait.

    Args:
        endpoints: Where this session listens / connects.
        keys: Key expressions to subscribe to (see :func:`position_key`).
        buffer_size: Samples kept per key (oldest handed-out ones are dropped first).
    """

    def __init__(self, endpoints: ZenohEndpoints, keys: Sequence[str], *, buffer_size: int = 4096) -> None:
        if not keys:
            raise ZenohBridgeError("a mocap subscriber needs at least one key")
        self.endpoints = endpoints
        self.counters = SubscriberCounters()
        self._buffer_size = max(16, int(buffer_size))
        self._feeds: dict[str, _Feed] = {key: _Feed() for key in keys}
        self._cond = threading.Condition()
        self._session = _open_session(endpoints)
        self._subscribers: list[Any] = []
        try:
            for key in keys:
                self._subscribers.append(self._session.declare_subscriber(key, self._callback(key)))
        except Exception as exc:
            self.close()
            raise ZenohBridgeError(f"zenoh subscriber on {list(keys)} could not be declared: {exc}") from exc

    def _callback(self, key: str) -> Any:
        feed = self._feeds[key]

        def on_sample(sample: Any) -> None:
            try:
                decoded = decode_sample(sample.payload.to_bytes())
            except Exception:  # bad payloads are counted, never raised into zenoh's thread
                with self._cond:
                    self.counters.decode_errors += 1
                return
            with self._cond:
                self._insert(feed, decoded)
                self._cond.notify_all()

        return on_sample

    def _insert(self, feed: _Feed, sample: MocapSample) -> None:
        if sample.sequence in feed.sequences:
            self.counters.duplicates += 1
            return
        self.counters.received += 1
        i = bisect.bisect_right(feed.times, sample.time_s)
        if i < feed.taken:  # older than what the loop already consumed: kept, never handed out
            self.counters.late += 1
            feed.taken += 1
        feed.times.insert(i, sample.time_s)
        feed.samples.insert(i, sample)
        feed.sequences.add(sample.sequence)
        excess = len(feed.samples) - self._buffer_size
        if excess > 0:
            for old in feed.samples[:excess]:
                feed.sequences.discard(old.sequence)
            del feed.samples[:excess], feed.times[:excess]
            lost = max(0, excess - feed.taken)
            self.counters.overflowed += lost
            feed.taken = max(0, feed.taken - excess)

    def _feed(self, key: str) -> _Feed | None:
        return self._feeds.get(key)

    def take(self, key: str, up_to_time_s: float = math.inf) -> list[MocapSample]:
        """Every sample of ``key`` not taken before and stamped ``<= up_to_time_s``, oldest first."""
        with self._cond:
            feed = self._feed(key)
            if feed is None:
                return []
            end = bisect.bisect_right(feed.times, up_to_time_s)
            if end <= feed.taken:
                return []
            out = feed.samples[feed.taken : end]
            feed.taken = end
            return out

    def latest(self, key: str, up_to_time_s: float = math.inf) -> MocapSample | None:
        """The newest sample of ``key`` stamped ``<= up_to_time_s`` (None if there is none)."""
        with self._cond:
            feed = self._feed(key)
            if feed is None:
                return None
            end = bisect.bisect_right(feed.times, up_to_time_s)
            return feed.samples[end - 1] if end else None

    def newest_time_s(self, key: str) -> float:
        """Stamp of the newest sample of ``key`` (-inf if none)."""
        with self._cond:
            feed = self._feed(key)
            return feed.times[-1] if feed is not None and feed.times else -math.inf

    def wait_for_time(self, key: str, time_s: float, timeout_s: float) -> bool:
        """Block (at most ``timeout_s`` of wall time) until a sample stamped ``>= time_s`` is held."""
        deadline = time.monotonic() + max(0.0, timeout_s)
        with self._cond:
            feed = self._feed(key)
            if feed is None:
                return False
            while not (feed.times and feed.times[-1] >= time_s):
                remaining = deadline - time.monotonic()
                if remaining <= 0.0:
                    return False
                self._cond.wait(remaining)
            return True

    def clear(self, key: str) -> None:
        """Forget every sample of ``key`` (a new track starts)."""
        with self._cond:
            feed = self._feed(key)
            if feed is not None:
                feed.times.clear()
                feed.samples.clear()
                feed.sequences.clear()
                feed.taken = 0

    def close(self) -> None:
        """Undeclare and close the session (idempotent, never raises)."""
        try:
            self._session.close()
        except Exception:
            log.debug("zenoh session close failed", exc_info=True)

    def __enter__(self) -> MocapSubscriber:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


__all__ = [
    "ENCODING_SCHEMA",
    "MOCAP_PREFIX",
    "PAYLOAD",
    "TRUTH_PREFIX",
    "MocapPublisher",
    "MocapSample",
    "MocapSubscriber",
    "SubscriberCounters",
    "ZenohBridgeError",
    "ZenohEndpoints",
    "decode_sample",
    "encode_sample",
    "open_publisher_or_none",
    "position_key",
]
