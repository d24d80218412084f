"""One AT conversation with an EvoLogics modem: one command outstanding at a time.

:meth:`AtSession.request` writes a command and waits for its answer (``OK``, a read's
value, ``ERROR <reason>``, ``OUT OF CONTEXT``, ``BUSY <reason>``): an answer that does not
come within ``command_timeout`` fails the command; ``BUSY`` is retried after
``busy_delay``, at most ``busy_retries`` times, then the command is dropped (counted
``busy_dropped``); ``ERROR`` fails it at once (counted ``errors``, ``out_of_context``).
Notifications go to ``on_notification(item, t_arrival)`` as they come, whatever command is
outstanding. An answer nobody waits for (a late one, after its timeout) is counted
``unexpected_answers`` and dropped. Bytes go in with :meth:`feed` (with their arrival
time, host clock), lines that do not parse are counted in ``framer.dropped``.
"""

from __future__ import annotations

import asyncio
from collections import Counter
from collections.abc import Callable

from medusa_onboard.common.clock import Clock
from medusa_onboard.links.modem.configs import EvologicsModemConfig
from medusa_onboard.links.modem.evologics import at


class CommandFailed(Exception):
    """A command got ``ERROR``, stayed ``BUSY`` or no answer; the message says which."""

    def __init__(self, message: str, answer: at.AnswerItem | None = None) -> None:
        super().__init__(message)
        self.answer = answer


def describe(cmd: at.CommandItem) -> str:
    """A command as text for messages (a payload shown by its length only)."""
    if isinstance(cmd, at.SendIm | at.SendIms | at.SendPbm | at.SendBurst):
        return f"AT{at.request_tag(cmd)} ({len(cmd.data)} bytes to {cmd.dst})"
    return at.format_command(cmd, eol=b"").decode("ascii", "replace")


class AtSession:
    """See the module docstring. ``write`` sends bytes to the modem; ``clock`` dates the
    answers (host clock [s])."""

    def __init__(self, cfg: EvologicsModemConfig, clock: Clock, write: Callable[[bytes], None],
                 on_notification: Callable[[at.OutputItem, float], None]) -> None:
        self.cfg = cfg
        self.clock = clock
        self.write = write
        self.on_notification = on_notification
        self.framer = at.OutputFramer(cfg.mode)
        self.stats: Counter[str] = Counter()
        self._lock = asyncio.Lock()
        self._waiting: tuple[at.CommandItem, asyncio.Future[at.AnswerItem]] | None = None

    def feed(self, data: bytes, t: float) -> None:
        """Bytes from the modem, arrived at host time ``t`` [s]."""
        for item in self.framer.feed(data):
            if isinstance(item, at.RawData):
                self.stats["raw_bytes"] += len(item.data)  # burst data: not used here
            elif at.is_answer(item):
                self._answer(item)  # type: ignore[arg-type]
            else:
                self.on_notification(item, t)

    def _answer(self, item: at.AnswerItem) -> None:
        waiting = self._waiting
        if waiting is None or waiting[1].done():
            self.stats["unexpected_answers"] += 1
            return
        cmd, fut = waiting
        if item.request and item.request != at.request_tag(cmd):
            self.stats["unexpected_answers"] += 1  # data mode: the answer names another
            return
        fut.set_result(item)

    def fail_all(self, reason: str) -> None:
        """The connection is gone: the outstanding command fails now."""
        if self._waiting is not None and not self._waiting[1].done():
            self._waiting[1].set_exception(CommandFailed(reason))

    async def request(self, cmd: at.CommandItem) -> tuple[at.AnswerItem, float, float]:
        """Send ``cmd``, return (answer, host time written, host time answered) [s];
        raises :class:`CommandFailed` (see the module docstring)."""
        cfg = self.cfg
        async with self._lock:
            for attempt in range(cfg.busy_retries + 1):
                if attempt:
                    await asyncio.sleep(cfg.busy_delay)
                answer, t_sent = await self._once(cmd)
                if isinstance(answer, at.Busy):
                    self.stats["busy"] += 1
                    continue
                if isinstance(answer, at.Error):
                    self.stats["out_of_context" if answer.out_of_context else "errors"] += 1
                    raise CommandFailed(f"{describe(cmd)}: ERROR {answer.reason}", answer)
                return answer, t_sent, self.clock.now()
            self.stats["busy_dropped"] += 1
            raise CommandFailed(f"{describe(cmd)}: BUSY {answer.reason} "
                                f"{cfg.busy_retries + 1} times", answer)

    async def _once(self, cmd: at.CommandItem) -> tuple[at.AnswerItem, float]:
        fut: asyncio.Future[at.AnswerItem] = asyncio.get_running_loop().create_future()
        self._waiting = (cmd, fut)
        self.framer.expect_value = isinstance(cmd, at.Read)
        t_sent = self.clock.now()
        try:
            self.write(at.format_command(cmd, eol=self.cfg.eol,
                                         data_mode=self.cfg.mode == "data"))
            return await asyncio.wait_for(fut, self.cfg.command_timeout), t_sent
        except TimeoutError:
            self.stats["timeouts"] += 1
            raise CommandFailed(f"{describe(cmd)}: no answer within "
                                f"{self.cfg.command_timeout:g} s") from None
        finally:
            self._waiting = None
            self.framer.expect_value = False
