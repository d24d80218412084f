"""The two byte-stream framers of the AT grammar (see :mod:`.at` for the protocol).

Pure: bytes in (any split), items out; a line that does not parse is counted by reason in
``dropped`` and skipped, and nothing raises.
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Callable
from typing import Any

from medusa_onboard.links.modem.evologics import at_commands, at_output
from medusa_onboard.links.modem.evologics.at_fields import BinaryHead, frame_binary
from medusa_onboard.links.modem.evologics.at_items import (
    CommandItem,
    GuardEscape,
    OutputItem,
    RawData,
)

MAX_LINE = 512
"""Longest text line a framer waits for; beyond it the buffer is dropped ("overlong")."""
ESCAPE = b"+++"
_TIES = b"+++AT"
_BES = re.compile(rb"\+\+\+AT([A-Z0-9?!@*&]{0,16}):([0-9]{1,4}):")
_BES_PARTIAL = re.compile(rb"\+\+\+AT[A-Z0-9?!@*&]{0,16}(?::[0-9]{0,4})?")
_EOL = re.compile(rb"[\r\n]")


class _Framer:
    _eol = _EOL

    def __init__(self, mode: str = "command") -> None:
        if mode not in ("command", "data"):
            raise ValueError(f"mode must be 'command' or 'data', not {mode!r}")
        self.mode = mode
        self.dropped: Counter[str] = Counter()
        """Lines skipped, by reason (``unknown``, ``bad_<field>``, ``payload_end``, ...)."""
        self._buf = bytearray()

    def pending(self) -> int:
        """Bytes held waiting for the rest of an item."""
        return len(self._buf)

    def clear(self) -> None:
        """Forget a partial item (after a reconnect)."""
        self._buf.clear()

    def _drop_through_eol(self, reason: str, start: int = 0) -> bool:
        """Skip up to and including the next line end after ``start``; False while none
        has arrived (the buffer is then kept, unless it grew past :data:`MAX_LINE`)."""
        m = self._eol.search(self._buf, start)
        if m is None:
            if len(self._buf) - start <= MAX_LINE:
                return False
            self.dropped["overlong"] += 1
            del self._buf[:]
            return True
        self.dropped[reason] += 1
        del self._buf[: m.end()]
        return True

    def _take(self, head: BinaryHead, end: int, consumed: int,
              build: Callable[[BinaryHead, bytes], Any]) -> Any:
        """A framed binary item: built from its payload ``[data_start, end)``, the first
        ``consumed`` bytes dropped; a bad field drops the whole item (counted)."""
        item = build(head, bytes(self._buf[head.data_start : end]))
        del self._buf[:consumed]
        if isinstance(item, str):
            self.dropped[item] += 1
            return True
        return item

    def _raw_prefix(self) -> RawData | None:
        """Data mode: the bytes before the next ``+++AT`` (keeping a tail that may be the
        start of one) as :class:`RawData`."""
        i = self._buf.find(_TIES)
        if i < 0:
            i = len(self._buf)
            for k in range(min(len(_TIES) - 1, len(self._buf)), 0, -1):
                if self._buf.endswith(_TIES[:k]):
                    i -= k
                    break
        if i == 0:
            return None
        raw = RawData(bytes(self._buf[:i]))
        del self._buf[:i]
        return raw


class OutputFramer(_Framer):
    """Bytes the modem wrote -> answers and notifications (the driver's reader).

    ``expect_value``: set it while an ``AT?`` read is outstanding in command mode, so an
    unrecognised printable line is taken as its :class:`Value` (otherwise it is counted
    as ``unknown``).
    """

    _eol = re.compile(rb"\n")

    def __init__(self, mode: str = "command") -> None:
        super().__init__(mode)
        self.expect_value = False

    def feed(self, data: bytes) -> list[OutputItem]:
        self._buf += data
        out: list[OutputItem] = []
        while self._buf:
            got = self._step_data() if self.mode == "data" else self._step_line()
            if got is False:
                break
            if got is not True:
                out.append(got)
        return out

    def _step_line(self) -> OutputItem | bool:
        head = frame_binary(self._buf, 0, at_output.BINARY_FIELDS, at_output.BINARY_LIMITS)
        if head is None:
            return False
        if isinstance(head, str):
            return self._drop_through_eol(head)
        if isinstance(head, BinaryHead):
            end = head.data_start + head.length
            if len(self._buf) < end + 2:
                return False
            if self._buf[end : end + 2] != b"\r\n":
                return self._drop_through_eol("payload_end")
            return self._take(head, end, end + 2, at_output.build_binary)
        nl = self._buf.find(b"\n")
        if nl < 0:
            return self._drop_through_eol("overlong")
        line = bytes(self._buf[:nl]).removesuffix(b"\r")
        del self._buf[: nl + 1]
        if not line:
            return True
        parsed = at_output.parse_text(line, expect_value=self.expect_value)
        if isinstance(parsed, str):
            self.dropped[parsed] += 1
            return True
        return parsed

    def _step_data(self) -> OutputItem | bool:
        raw = self._raw_prefix()
        if raw is not None:
            return raw
        m = _BES.match(self._buf)
        if m is None:
            head = bytes(self._buf[:32])
            if _TIES.startswith(head) or _BES_PARTIAL.fullmatch(head) is not None:
                return False
            self.dropped["bes_header"] += 1
            item = RawData(bytes(self._buf[:1]))
            del self._buf[:1]
            return item
        end = m.end() + int(m.group(2))
        if len(self._buf) < end + 2:
            return False
        if self._buf[end : end + 2] != b"\r\n":
            return self._drop_through_eol("payload_end", m.end())
        body = bytes(self._buf[m.end() : end])
        request = bytes(m.group(1)).decode("ascii")  # before the buffer under m changes
        del self._buf[: end + 2]
        parsed = parse_output(body, request=request)
        if isinstance(parsed, str):
            self.dropped[parsed] += 1
            return True
        return parsed


def parse_output(
    body: bytes, *, request: str = "", expect_value: bool = False
) -> OutputItem | str:
    """One complete modem item (no terminator; a binary payload must end exactly at the
    end of ``body``), or the reason it is not one."""
    head = _whole_binary(body, at_output.BINARY_FIELDS, at_output.BINARY_LIMITS)
    if head is False:
        return at_output.parse_text(body, request, expect_value)
    if isinstance(head, str):
        return head
    return at_output.build_binary(head, body[head.data_start :])


def _whole_binary(
    body: bytes, table: dict[bytes, int], limits: dict[bytes, int]
) -> BinaryHead | str | bool:
    """The binary header of a complete item whose payload ends with ``body``; False for a
    text line; a reason when it is neither."""
    head = frame_binary(body, 0, table, limits)
    if head is None:
        return "bad_header"
    if isinstance(head, BinaryHead) and head.data_start + head.length != len(body):
        return "payload_end"
    return head


class InputFramer(_Framer):
    """Bytes the host wrote -> commands (the emulator's reader).

    In data mode a held ``+++`` may be the guard-time escape or the start of a
    ``+++AT`` command: only time tells, so call :meth:`guard_elapsed` when the guard
    time passed with no new byte.
    """

    def feed(self, data: bytes) -> list[CommandItem]:
        self._buf += data
        out: list[CommandItem] = []
        while self._buf:
            if self.mode == "data":
                raw = self._raw_prefix()
                if raw is not None:
                    out.append(raw)
                    continue
                if len(self._buf) < len(_TIES):
                    break
                got = self._step_command(len(ESCAPE))
            else:
                got = self._step_command(0)
            if got is False:
                break
            if got is not True:
                out.append(got)
        return out

    def guard_elapsed(self) -> list[CommandItem]:
        """Data mode, after a guard time of silence: a held bare ``+++`` is the escape to
        command mode (:class:`GuardEscape`); any other held prefix is burst data."""
        if self.mode != "data" or not self._buf or not _TIES.startswith(self._buf):
            return []
        held = bytes(self._buf)
        self._buf.clear()
        return [GuardEscape()] if held == ESCAPE else [RawData(held)]

    def _step_command(self, start: int) -> CommandItem | bool:
        head = frame_binary(self._buf, start, at_commands.BINARY_FIELDS,
                            at_commands.BINARY_LIMITS)
        if head is None:
            return False
        if isinstance(head, str):
            return self._drop_through_eol(head, start)
        if isinstance(head, BinaryHead):
            end = head.data_start + head.length
            if len(self._buf) < end + 1:
                return False
            if self._buf[end] not in b"\r\n":
                return self._drop_through_eol("payload_end", end)
            return self._take(head, end, end + 1, at_commands.build_binary)
        m = _EOL.search(self._buf, start)
        if m is None:
            return self._drop_through_eol("overlong", start)
        line = bytes(self._buf[start : m.start()])
        del self._buf[: m.end()]
        if not line:
            return True
        parsed = at_commands.parse_text(line)
        if isinstance(parsed, str):
            self.dropped[parsed] += 1
            return True
        return parsed


def parse_command(body: bytes) -> CommandItem | str:
    """One complete command without its end-of-line (and without a data-mode ``+++``)."""
    head = _whole_binary(body, at_commands.BINARY_FIELDS, at_commands.BINARY_LIMITS)
    if head is False:
        return at_commands.parse_text(body)
    if isinstance(head, str):
        return head
    return at_commands.build_binary(head, body[head.data_start :])


