"""One AT conversation with an EvoLogics modem: one command outstanding at a time.

Commands wait in a queue; the next one is written as soon as the one before is answered,
synchronously (inside :meth:`AtSession.submit` when the modem is idle, inside
:meth:`AtSession.feed` when the answer arrives), so in lockstep SITL a command goes out
in the frame that asked for it whatever order the event loop runs tasks in.

:meth:`AtSession.request` waits for the answer (``OK``, a read's value, ``ERROR
<reason>``, ``OUT OF CONTEXT``, ``BUSY <reason>``): an answer that does not come within
``command_timeout`` fails the command (counted ``timeouts``); ``BUSY`` is retried after
``busy_delay``, at most ``busy_retries`` times, then the command is dropped (counted
``busy_dropped``); ``ERROR`` fails it at once (counted ``errors``, ``out_of_context``).
Notifications go to ``on_notification(item, t_arrival)`` as they come, whatever command
is outstanding. An answer nobody waits for (a late one, after its timeout) is counted
``unexpected_answers`` and dropped. Bytes go in with :meth:`feed` (with their arrival time,
host clock); lines that do not parse are counted in ``framer.dropped``.
"""

from __future__ import annotations

import asyncio
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass

from medusa_onboard.common.clock import Clock
from medusa_onboard.links.modem.configs import EvologicsModemConfig
from medusa_onboard.links.modem.evologics import at

Answered = tuple[at.AnswerItem, float, float]
"""(answer, host time the command was written, host time answered) [s]."""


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


@dataclass
class _Outstanding:
    cmd: at.CommandItem
    fut: asyncio.Future[Answered]
    t_sent: float
    timer: asyncio.TimerHandle


class AtSession:
    """See the module docstring. ``write`` sends bytes to the modem (raises
    :class:`CommandFailed` when there is no connection); ``clock`` dates the answers."""

    def __init__(self, cfg: EvologicsModemConfig, clock: Clock, write: Callable[[bytes], None],
                 on_notification: Callable[[at.OutputItem, float], None]) -> None:
        self.cfg = cfg
        self.clock = clock
        self.write = write
        self.on_notification = on_notification
        self.framer = at.OutputFramer(cfg.mode)
        self.stats: Counter[str] = Counter()
        self._queue: deque[tuple[at.CommandItem, asyncio.Future[Answered]]] = deque()
        self._current: _Outstanding | None = None

    # ------------------------------------------------------------------ bytes in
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
        cur = self._current
        if cur is None or (item.request and item.request != at.request_tag(cur.cmd)):
            self.stats["unexpected_answers"] += 1  # late, or (data mode) for another
            return
        self._finish()
        if not cur.fut.done():
            cur.fut.set_result((item, cur.t_sent, self.clock.now()))
        self._next()

    # ------------------------------------------------------------------ commands out
    def submit(self, cmd: at.CommandItem) -> asyncio.Future[Answered]:
        """Queue ``cmd`` (written at once when nothing is outstanding); the future is its
        answer, or :class:`CommandFailed` on a timeout or a lost connection."""
        fut: asyncio.Future[Answered] = asyncio.get_running_loop().create_future()
        self._queue.append((cmd, fut))
        self._next()
        return fut

    def _next(self) -> None:
        while self._current is None and self._queue:
            cmd, fut = self._queue.popleft()
            if fut.done():
                continue
            t_sent = self.clock.now()
            try:
                self.write(at.format_command(cmd, eol=self.cfg.eol,
                                             data_mode=self.cfg.mode == "data"))
            except CommandFailed as e:
                fut.set_exception(e)
                continue
            timer = asyncio.get_running_loop().call_later(self.cfg.command_timeout,
                                                          self._timed_out)
            self._current = _Outstanding(cmd, fut, t_sent, timer)
            self.framer.expect_value = isinstance(cmd, at.Read)

    def _finish(self) -> None:
        if self._current is not None:
            self._current.timer.cancel()
        self._current = None
        self.framer.expect_value = False

    def _timed_out(self) -> None:
        cur = self._current
        if cur is None:
            return
        self._finish()
        self.stats["timeouts"] += 1
        if not cur.fut.done():
            cur.fut.set_exception(CommandFailed(
                f"{describe(cur.cmd)}: no answer within {self.cfg.command_timeout:g} s"))
        self._next()

    def fail_all(self, reason: str, cancel: bool = False) -> None:
        """The connection is gone: the outstanding and queued commands fail now
        (``cancel``: are cancelled, when the driver closes and nobody waits any more)."""
        cur = self._current
        self._finish()
        pending = [cur.fut] if cur is not None else []
        pending += [fut for _, fut in self._queue]
        self._queue.clear()
        for fut in pending:
            if fut.done():
                continue
            if cancel:
                fut.cancel()
            else:
                fut.set_exception(CommandFailed(reason))

    async def request(self, cmd: at.CommandItem,
                      first: asyncio.Future[Answered] | None = None) -> Answered:
        """Send ``cmd`` (or wait for ``first``, its :meth:`submit` already made) and
        return its answer, retrying BUSY; raises :class:`CommandFailed` (module doc)."""
        cfg = self.cfg
        fut = first if first is not None else self.submit(cmd)
        for attempt in range(cfg.busy_retries + 1):
            if attempt:
                await asyncio.sleep(cfg.busy_delay)
                fut = self.submit(cmd)
            answered = await fut
            answer = answered[0]
            if isinstance(answer, at.Busy):
                self.stats["busy"] += 1
                continue
            if isinstance(answer, at.Error):
                self.stats["out_of_context" if answer.out_of_context else "errors"] += 1
                raise CommandFailed(f"{describe(cmd)}: ERROR {answer.reason}", answer)
            return answered
        self.stats["busy_dropped"] += 1
        raise CommandFailed(f"{describe(cmd)}: BUSY {answer.reason} "
                            f"{cfg.busy_retries + 1} times", answer)
