"""The browser ground station's state and what a page may ask of it (no network here).

:class:`Station` owns one source (a live :class:`~medusa_onboard.monitor.sources.
LiveSource` or a :class:`~medusa_onboard.monitor.web.replay.ReplayPlayer`), the
:class:`~medusa_onboard.monitor.fleet.FleetModel` it feeds, the thinned
:class:`~medusa_onboard.monitor.web.tracks.Tracks` and the command signer. :meth:`pump`
reads what arrived; :meth:`view` is one page's next JSON message (:mod:`.state`);
:meth:`handle` answers one message from a page (JSON text):

- ``{"type": "command", "action": A, "sysids": [N, ...], "value": d}``: each vehicle's
  command signed and sent (:func:`~medusa_onboard.monitor.dispatch.send_signed`; the page
  asked the operator to confirm it, and for d first); refused with the reason on a replay,
  without ``--keys`` or without that vehicle's key;
- ``{"type": "seek", "t": T}``, ``{"type": "play"}``, ``{"type": "pause"}``,
  ``{"type": "speed", "speed": X}``: the replay's head (refused live); a seek starts from
  the nearest checkpoint of the picture (:mod:`.checkpoints`, every ``checkpoint_every``
  s of log).

Anything else (not JSON, not an object, an unknown type, a bad field) is counted in
:attr:`Station.bad_messages` and answered ``{"type": "error", "text": ...}``; never raised.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any

from medusa_onboard.monitor.commands import COMMANDS, CommandSigner
from medusa_onboard.monitor.dispatch import send_signed, unavailable
from medusa_onboard.monitor.fleet import FleetModel, Thresholds
from medusa_onboard.monitor.sources import Message
from medusa_onboard.monitor.web.checkpoints import EVERY, Checkpoints
from medusa_onboard.monitor.web.replay import ReplayPlayer
from medusa_onboard.monitor.web.state import SlotTable, origin_json, snapshot
from medusa_onboard.monitor.web.tracks import Thinning, Tracks

MAX_MESSAGE = 4096  # bytes of one page message at most


class BadMessage(ValueError):
    """A page's message that cannot be acted on; the text says why."""


@dataclass
class PageCursor:
    """What one page already has: tracks up to these sequence numbers, the log up to a
    count (:meth:`Station.view`); reset when a replay seeks back."""

    tracks: dict[int, int] = field(default_factory=dict)
    log: int = 0
    epoch: int = -1  # the station's epoch the page's copy belongs to


class Station:
    """See the module docstring. ``source``: what :meth:`pump` reads (``poll()`` live,
    ``advance()`` a replay); ``slots``: the mission's slots, if given."""

    def __init__(self, source: Any, signer: CommandSigner | None = None, *,
                 thresholds: Thresholds | None = None, slots: SlotTable | None = None,
                 thinning: Thinning | None = None, tlog: str | None = None,
                 checkpoint_every: float = EVERY) -> None:
        self.source = source
        self.signer = signer
        self.thresholds = thresholds or Thresholds()
        self.slots = slots
        self.thinning = thinning or Thinning()
        self.tlog = tlog
        self.bad_messages = 0  # page messages refused (malformed or unknown)
        self.model_errors = 0  # MAVLink messages the model failed on
        self.epoch = 0  # grows when the picture is rebuilt (a replay seeking back)
        self.checkpoints = Checkpoints(source.t0, checkpoint_every) if self.replay else None
        self._reset()

    def _reset(self) -> None:
        self.model = FleetModel(self.thresholds)
        self.tracks = Tracks(self.thinning)
        self.epoch += 1

    @property
    def replay(self) -> bool:
        return isinstance(self.source, ReplayPlayer)

    # ------------------------------------------------------------------ data
    def _apply(self, msgs: list[tuple[float, Message]]) -> None:
        model, tracks = self.model, self.tracks
        for t, msg in msgs:
            try:
                v = model.update(msg, t, trust=self.source.trust(msg.get_srcSystem()))
            except Exception:  # a value the model did not expect: counted, never a crash
                self.model_errors += 1
                continue
            if v is not None and msg.get_type() == "GLOBAL_POSITION_INT":
                tracks.add(v.sysid, t, v.x, v.y)

    def pump(self) -> None:
        """Read what the source has (live: waiting datagrams; replay: the head moved on)."""
        self.apply(self.source.advance() if self.replay else self.source.poll())

    def apply(self, msgs: list[tuple[float, Message]]) -> None:
        """The messages into the model and the tracks; a replay's picture checkpointed."""
        self._apply(msgs)
        if self.checkpoints is not None:
            player: ReplayPlayer = self.source
            self.checkpoints.offer(player.t, player.applied, self.model, self.tracks)

    def now(self) -> float:
        return self.source.now()

    def hello(self) -> dict[str, Any]:
        """The first message to a page: what the station is and can do."""
        return {
            "type": "hello", "source": self.source.description, "tlog": self.tlog,
            "replay": self.source.state() if self.replay else None,
            "commands": {a: {"label": c.label, "needs_value": c.param1 is None}
                         for a, c in COMMANDS.items()},
            "commands_unavailable": unavailable(self.source, self.signer),
            "origin": origin_json(self.model),
            "slots_from": "mission" if self.slots else "leaders",
            "track_max": self.thinning.max_points,
        }

    def view(self, page: PageCursor) -> dict[str, Any]:
        """The next state message for ``page`` (moves its cursors)."""
        reset = page.epoch != self.epoch
        if reset:
            page.tracks, page.log, page.epoch = {}, 0, self.epoch
        msg = snapshot(self.model, self.tracks, self.now(), cursors=page.tracks,
                       log_cursor=page.log, slots=self.slots)
        page.log = self.model.log_count
        msg["reset"] = reset
        msg["replay"] = self.source.state() if self.replay else None
        msg["stats"] = {"malformed": self.source_malformed(), "bad_messages": self.bad_messages,
                        "model_errors": self.model_errors, "track_points": self.tracks.size()}
        return msg

    def source_malformed(self) -> int:
        return int(getattr(self.source, "malformed", 0))

    # ------------------------------------------------------------------ a page's asks
    def handle(self, text: str | bytes) -> dict[str, Any]:
        """The answer to one page message (see the module docstring); never raises."""
        try:
            return self._handle(text)
        except BadMessage as e:
            self.bad_messages += 1
            return {"type": "error", "text": str(e)}

    def _handle(self, text: str | bytes) -> dict[str, Any]:
        if len(text) > MAX_MESSAGE:
            raise BadMessage(f"message of {len(text)} bytes (at most {MAX_MESSAGE})")
        try:
            msg = json.loads(text)
        except (ValueError, UnicodeDecodeError) as e:
            raise BadMessage(f"not JSON: {e}") from None
        if not isinstance(msg, dict):
            raise BadMessage("not a JSON object")
        kind = msg.get("type")
        if kind == "command":
            return self._command(msg)
        if kind in ("seek", "play", "pause", "speed"):
            return self._replay(kind, msg)
        raise BadMessage(f"unknown message type {kind!r}")

    def _command(self, msg: dict[str, Any]) -> dict[str, Any]:
        action, sysids, value = msg.get("action"), msg.get("sysids"), msg.get("value")
        if action not in COMMANDS:
            raise BadMessage(f"unknown command {action!r}")
        if (not isinstance(sysids, list) or not sysids
                or not all(type(s) is int and 1 <= s <= 254 for s in sysids)):
            raise BadMessage(f"sysids must be a list of system ids 1..254, got {sysids!r}")
        if value is not None and (isinstance(value, bool)
                                  or not isinstance(value, int | float)):
            raise BadMessage(f"value must be a number, got {value!r}")
        why = unavailable(self.source, self.signer)
        results = []
        for sysid in sysids:
            if why is None and self.signer is not None:
                err = send_signed(self.source, self.signer, sysid, action,
                                  None if value is None else float(value))
            else:
                err = f"commands unavailable ({why})"
            results.append({"sysid": sysid, "sent": err is None, "why": err})
        return {"type": "command_result", "action": action, "label": COMMANDS[action].label,
                "value": value, "results": results}

    def _replay(self, kind: str, msg: dict[str, Any]) -> dict[str, Any]:
        if not self.replay:
            raise BadMessage(f"{kind}: only a replay has a time slider")
        player: ReplayPlayer = self.source
        if kind == "seek":
            t = msg.get("t")
            if isinstance(t, bool) or not isinstance(t, int | float) or not math.isfinite(t):
                raise BadMessage(f"seek needs a time t [s], got {t!r}")
            self._seek(player, float(t))
        elif kind == "speed":
            x = msg.get("speed")
            if isinstance(x, bool) or not isinstance(x, int | float) or not 0 < x <= 1000:
                raise BadMessage(f"speed must be a number in (0, 1000], got {x!r}")
            player.speed = float(x)
        else:
            player.playing = kind == "play"
            if player.playing and player.t >= player.t_end:
                self._reset()  # play again from the start
                self.apply(player.seek(player.t0)[1])
        return {"type": "replay", **player.state()}

    def _seek(self, player: ReplayPlayer, t: float) -> None:
        """The head to ``t`` [s]: from the latest checkpoint at or before it when that is
        behind ``t`` and (seeking back) before the head or (forward) after it; else back
        from the log's start or on from the head (:mod:`.checkpoints`)."""
        t = min(max(t, player.t0), player.t_end)
        cps = self.checkpoints
        cp = cps.before(t) if cps is not None else None
        if cp is not None and (t < player.t or cp.t > player.t):
            self.model, self.tracks = cp.restore()
            self.epoch += 1
            player.resume_from(cp.index, cp.t)
        elif t < player.t:
            self._reset()
            player.resume_from(0, player.t0)
        for b in cps.boundaries(player.t, t) if cps is not None else ():
            self.apply(player.seek(b)[1])  # a checkpoint at each one passed
        self.apply(player.seek(t)[1])
