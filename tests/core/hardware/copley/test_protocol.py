"""The ASCII codec: replies parsed or refused with the command named, commands the drive
parses or answers with Copley's codes, and the error table itself."""

from __future__ import annotations

import pytest

from terrain_jump.hardware.copley import protocol as p


def test_the_error_table_has_copleys_codes_1_to_48() -> None:
    assert sorted(p.ERROR_CODES) == list(range(1, 49))
    assert "start a move while moving" in p.ERROR_CODES[18]
    assert "parsing" in p.ERROR_CODES[33]
    assert "underflow" in p.ERROR_CODES[23] and "overflow" in p.ERROR_CODES[24]


def test_replies_parse_to_values_or_a_drive_error_with_its_meaning() -> None:
    assert p.parse_reply(b"ok").values == ()
    assert p.parse_reply(b"v -1234").value == -1234
    assert p.parse_reply(b"v 0x1f 2").values == (31, 2)
    with pytest.raises(p.DriveErrorReply) as info:
        p.parse_reply(b"e 18", "t 1")
    assert info.value.code == 18
    assert str(info.value) == ("the drive refused 't 1': error 18 (attempt to start a move "
                               "while moving)")


@pytest.mark.parametrize("line", [b"", b"okk", b"v", b"v 12a", b"e 1 2", b"\xfb\x00", b"x 1"])
def test_anything_else_is_a_garbled_reply_naming_the_command(line: bytes) -> None:
    with pytest.raises(p.GarbledReplyError, match="g r0xa0"):
        p.parse_reply(line, "g r0xa0")


def test_commands_format_as_copley_writes_them() -> None:
    assert p.segment_command(5, -120, 4711) == b"s r0x115 5 -120 4711\r"
    assert p.get_command(p.Register.PVT_BUFFER) == b"g r0x115\r"
    assert p.set_command(p.Register.DESIRED_STATE, 21) == b"s r0x24 21\r"
    assert p.trajectory_command(1) == b"t 1\r"
    with pytest.raises(ValueError, match="0..255 ms"):
        p.segment_command(256, 0, 0)


@pytest.mark.parametrize(("line", "code"), [
    (b"s r0xzz 1", p.E_PARSE), (b"g r0x24 5", p.E_TOO_MUCH_DATA),
    (b"s r0x24", p.E_NOT_ENOUGH_DATA), (b"hello", p.E_UNKNOWN_COMMAND),
    (b"t", p.E_PARSE), (b"s 0x24 1", p.E_PARSE), (b"\xff", p.E_PARSE),
])
def test_malformed_commands_carry_the_code_the_drive_answers(line: bytes, code: int) -> None:
    with pytest.raises(p.CommandParseError) as info:
        p.parse_command(line)
    assert info.value.code == code


def test_a_well_formed_command_round_trips() -> None:
    cmd = p.parse_command(p.segment_command(3, 100, -7)[:-1])
    assert (cmd.kind, cmd.register, cmd.values) == ("s", 0x115, (3, 100, -7))
    assert p.parse_command(b"s r0x115 0x8000").values == (0x8000,)
