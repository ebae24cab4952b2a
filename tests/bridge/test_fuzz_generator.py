"""Properties of mavlink_bridge.fuzz: valid frames parse back byte for byte, corrupted ones are dropped.

Each input goes through the link ingest path the vehicle uses (CodecLink via a MemoryLink pair),
on a fresh link, so one input's leftover parser state cannot hide or create another's result.
"""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mavlink_bridge.fuzz import (
    CATEGORIES,
    FOREIGN_SYSTEM,
    PROTECTED_COMMANDS,
    STUCK_HEAD,
    VALID_CATEGORIES,
    FuzzGenerator,
    FuzzInput,
    message_ids,
)
from mavlink_bridge.link import MemoryLink
from mavlink_bridge.mavlink import mavlink2 as M

KEY = bytes(range(100, 132))


def receive(data: bytes, *, key: bytes | None = None) -> list[object]:
    sender, receiver = MemoryLink.pair((1, 191), (1, 1))
    if key is not None:
        receiver.enable_signing(key)
    sender.send_bytes(data)
    return list(receiver.recv_all())


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), category=st.sampled_from(sorted(VALID_CATEGORIES)))
def test_valid_frames_parse_back_byte_for_byte(seed: int, category: str) -> None:
    fi = FuzzGenerator(seed).make(category)
    msgs = receive(fi.data)
    assert fi.expect_valid
    assert len(msgs) == 1, fi
    msg = msgs[0]
    assert msg.get_msgId() == fi.msg_id  # type: ignore[attr-defined]
    assert bytes(msg.get_msgbuf()) == fi.data  # type: ignore[attr-defined]
    assert (fi.data[0] == 0xFE) == (category == "mavlink1")


@settings(max_examples=400, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    category=st.sampled_from(["bad_crc_extra", "bit_flip", "truncated", "bad_signature"]),
)
def test_corrupted_frames_are_dropped(seed: int, category: str) -> None:
    fi = FuzzGenerator(seed, signing_key=KEY).make(category)
    assert not fi.expect_valid
    key = KEY if category == "bad_signature" else None
    assert receive(fi.data, key=key) == [], fi


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_garbage_never_raises(seed: int) -> None:
    fi = FuzzGenerator(seed).make("garbage")
    receive(fi.data)  # meaningless bytes: only must not raise (a valid frame by chance is allowed)


def test_a_keyless_receiver_accepts_badly_signed_frames() -> None:
    """Signing off: pymavlink (like the C library) does not check signatures at all."""
    fi = FuzzGenerator(5, signing_key=KEY).make("bad_signature")
    assert len(receive(fi.data)) == 1


def test_every_category_and_every_message_id_is_reached() -> None:
    gen = FuzzGenerator(11)
    seen_categories: set[str] = set()
    seen_ids: set[int] = set()
    for fi in gen.batch(30_000):
        seen_categories.add(fi.category)
        seen_ids.add(fi.msg_id)
    assert seen_categories == set(CATEGORIES)
    assert set(message_ids()) <= seen_ids


def test_state_changing_commands_are_addressed_elsewhere() -> None:
    gen = FuzzGenerator(3, weights={"valid_boundary": 1.0}, msg_ids=[M.MAVLINK_MSG_ID_COMMAND_LONG])
    protected = 0
    for fi in gen.batch(3000):
        (msg,) = receive(fi.data)
        if int(msg.command) in PROTECTED_COMMANDS:  # type: ignore[attr-defined]
            protected += 1
            assert msg.target_system == FOREIGN_SYSTEM  # type: ignore[attr-defined]
    assert protected > 0


def test_same_seed_same_stream() -> None:
    a = [fi.data for fi in FuzzGenerator(9).batch(500)]
    b = [fi.data for fi in FuzzGenerator(9).batch(500)]
    assert a == b


def test_the_stuck_head_is_generated_and_swallows_a_following_frame_on_one_parser() -> None:
    """Why the bench sends it: a stream parser waits for the 255 bytes FD FF announces."""
    gen = FuzzGenerator(2, weights={"garbage": 1.0})
    assert any(fi.data == STUCK_HEAD for fi in gen.batch(200))
    valid = FuzzGenerator(2, weights={"valid_boundary": 1.0}).next()
    assert isinstance(valid, FuzzInput)
    assert len(receive(valid.data)) == 1
    assert receive(STUCK_HEAD + valid.data) == []


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"weights": {"nope": 1.0}}, "unknown fuzz categories"), ({"weights": {"garbage": 0.0}}, "positive weight"),
     ({"msg_ids": [9999]}, "not in the dialect")],
)  # fmt: skip
def test_bad_configuration_is_a_named_error(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        FuzzGenerator(1, **kwargs)  # type: ignore[arg-type]
