"""The ``medusa-monitor`` dashboard (textual): vehicles, formation and alerts, log, commands.

Layout, top to bottom: a status line (source, .tlog, command target, keys), a table with a
row per vehicle, whatever the number of followers (id, type, mode, armed, north / east of
the mission origin [m], lat / lon, heading [deg], speed [m/s], depth [m] and its age
(``r2``: relayed by leader 2), link: messages/s and the acoustic drop rate, last heard [s
ago]), the formation panel (per follower: eps, delta, range success rate, position sigma,
its mode and depth as the leaders relay them, its position reconstructed on the leaders'
fixes; then the alerts), the log (STATUSTEXT, COMMAND_ACK and the commands sent). Both
panels grow with the fleet.

Keys: the commands of :data:`~medusa_onboard.monitor.commands.COMMANDS` (h hold, c resume,
x abort, s start, m arm, n disarm, d set d) act on the vehicle selected in the table (arrow
keys), or on every vehicle after ``t`` (toggle); each asks for a confirmation (y / n; set d
asks for d first). ``q`` quits. Messages are read every :data:`POLL_PERIOD` s and the view
redrawn every :data:`VIEW_PERIOD` s.
"""

from __future__ import annotations

import contextlib
import math
import time
from pathlib import Path
from typing import Protocol

from rich.text import Text
from textual.app import App, ComposeResult
from textual.binding import Binding
from textual.containers import Vertical
from textual.css.query import NoMatches
from textual.screen import ModalScreen
from textual.widgets import Footer, Input, Label, RichLog, Static

from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.monitor.commands import COMMANDS, CommandSigner
from medusa_onboard.monitor.depth import DepthReading, depth_cell
from medusa_onboard.monitor.dispatch import send_signed, unavailable
from medusa_onboard.monitor.fleet import FleetModel, Formation, VehicleState

TABLE_HEIGHT = 7  # lines of the vehicle table at least (a header and a row per vehicle)
FORMATION_HEIGHT = 7  # lines of the formation panel of one follower (2 more per follower)
"""The CSS's heights of the two panels (MonitorApp.CSS), grown with the fleet."""
POLL_PERIOD = 0.05  # s between reads of the source
VIEW_PERIOD = 0.5  # s between redraws (benchmarks/monitor_cost.py: the redraw is the cost)

COLUMNS = {"id": 3, "type": 8, "mode": 12, "armed": 5, "north [m]": 9, "east [m]": 9,
           "lat": 10, "lon": 10, "hdg [deg]": 9, "speed [m/s]": 11, "depth [m]": 13,
           "link": 16,
           "heard [s]": 9, "trust": 14}
"""The vehicle table's columns and their widths [characters]."""


def table_text(rows: list[tuple[str, ...]], selected: int | None,
               stale: set[int] = frozenset()) -> Text:
    """The vehicle table: a header line, then one line per row (``selected``: its index,
    shown reversed; ``stale``: indices shown red). Plain text in a Static: a DataTable
    redrew every cell at each update, twice the monitor's whole budget
    (benchmarks/monitor_cost.py)."""
    def line(cells: tuple[str, ...]) -> str:
        return " ".join(c[:w].ljust(w) for c, w in zip(cells, COLUMNS.values(), strict=True))

    t = Text()
    t.append(" " + line(tuple(COLUMNS)) + "\n", style="bold")
    for i, cells in enumerate(rows):
        style = ("reverse " if i == selected else "") + ("red" if i in stale else "")
        t.append(" " + line(cells) + "\n", style=style.strip())
    return t


class Source(Protocol):
    """What the dashboard reads (:mod:`medusa_onboard.monitor.sources`)."""

    replay: bool
    description: str
    malformed: int  # bytes or frames dropped

    def poll(self) -> list: ...
    def now(self) -> float: ...
    def send(self, frame: bytes) -> bool: ...
    def send_command(self, sysid: int, frame: bytes) -> str | None: ...
    def trust(self, sysid: int) -> str: ...
    def flush(self) -> None: ...
    def close(self) -> None: ...


def _num(v: float | None, fmt: str) -> str:
    return "-" if v is None or not math.isfinite(v) else format(v, fmt)


def vehicle_row(v: VehicleState, now: float, window: float,
                depth: DepthReading | None = None) -> tuple[str, ...]:
    """The table cells of one vehicle at ``now`` (``depth``: its newest,
    :meth:`FleetModel.depth_of`)."""
    link = f"{v.rate(now, window):.1f}/s"
    if v.drop_rate is not None:
        link += f" drop {100 * v.drop_rate:.0f}%"
    hdg = None if v.heading is None else math.degrees(v.heading) % 360.0
    return (str(v.sysid), v.role, v.mode, "yes" if v.armed else "no", _num(v.x, ".1f"),
            _num(v.y, ".1f"), _num(v.lat, ".6f"), _num(v.lon, ".6f"), _num(hdg, ".0f"),
            _num(v.speed, ".2f"), depth_cell(depth, now, v.sysid), link,
            _num(now - v.last_heard, ".1f"), v.trust)


def formation_text(fs: list[Formation], alerts: list, now: float = math.nan) -> Text:
    """The formation panel's text: two lines per follower of ``fs`` (with several, each
    headed by its id), then the alerts (``now``: the receive time the depth's age is
    from)."""
    t = Text()
    for f in fs:
        who = "" if len(fs) == 1 else f"follower {f.follower}: "
        rs = "-" if f.range_success is None else (
            f"{100 * f.range_success:.0f}% ({f.ranges_ok} ok, {f.ranges_timeout} timed out)")
        t.append(f"{who}eps {_num(f.eps, '+.2f')} m   delta {_num(f.delta, '+.2f')} m   "
                 f"ranges {rs}   pos_sd {_num(f.pos_sd, '.2f')} m\n")
        rec = "-" if f.reconstructed is None else (
            f"N {f.reconstructed[0]:.1f} E {f.reconstructed[1]:.1f} m")
        t.append(f"{' ' * len(who)}follower on the leaders' fixes: {rec}   "
                 f"follower mode relayed by the leaders: {f.relayed_mode or '-'}   "
                 f"depth relayed: {depth_cell(f.relayed_depth, now, -1)}\n")
    if alerts:
        for a in alerts:
            t.append(f"ALERT {a.text}\n", style="bold red")
    else:
        t.append("no alert", style="green")
    return t


class ConfirmScreen(ModalScreen[bool]):
    """Asks y / n for ``question``."""

    BINDINGS = [Binding("y", "answer(True)", "yes"), Binding("n", "answer(False)", "no"),
                Binding("escape", "answer(False)", "no")]

    def __init__(self, question: str) -> None:
        super().__init__()
        self.question = question

    def compose(self) -> ComposeResult:
        yield Vertical(Label(self.question), Label("[y] yes   [n] no"), id="dialog")

    def action_answer(self, yes: bool) -> None:
        self.dismiss(yes)


class ValueScreen(ModalScreen[float | None]):
    """Asks for a number > 0 (Enter: done, Escape: cancel)."""

    BINDINGS = [Binding("escape", "cancel", "cancel")]

    def __init__(self, question: str) -> None:
        super().__init__()
        self.question = question

    def compose(self) -> ComposeResult:
        yield Vertical(Label(self.question), Input(placeholder="value, then Enter", id="value"),
                       id="dialog")

    def on_input_submitted(self, event: Input.Submitted) -> None:
        try:
            v = float(event.value)
        except ValueError:
            v = math.nan
        if math.isfinite(v) and v > 0:
            self.dismiss(v)
        else:
            self.notify(f"not a number > 0: {event.value!r}", severity="error")

    def action_cancel(self) -> None:
        self.dismiss(None)


class MonitorApp(App):
    """The dashboard on ``source`` (live or replay); ``signer`` signs the commands (None:
    commands unavailable, e.g. in a replay)."""

    TITLE = "medusa-monitor"
    CSS = """
    #status { height: 1; background: $boost; }
    #vehicles { height: 7; overflow: hidden; }
    #formation { height: 7; border: round $primary; padding: 0 1; }
    #log { border: round $secondary; }
    #dialog { width: 70; height: auto; border: thick $warning; padding: 1 2;
              background: $surface; }
    ConfirmScreen, ValueScreen { align: center middle; }
    """
    BINDINGS = [
        *(Binding(c.key, f"command('{c.action}')", c.label.lower()) for c in COMMANDS.values()),
        Binding("t", "toggle_target", "target"),
        Binding("up", "select(-1)", "select", show=False, priority=True),
        Binding("down", "select(1)", "select", show=False, priority=True),
        Binding("q", "quit", "quit"),
    ]

    def __init__(self, source: Source, model: FleetModel | None = None,
                 signer: CommandSigner | None = None, tlog: Path | None = None) -> None:
        super().__init__()
        self.source = source
        self.model = model or FleetModel()
        self.signer = signer
        self.tlog = tlog
        self.target_all = False
        self._log_seen = 0
        self._shown: dict[str, object] = {}  # what the panels show
        self._heights = {"#vehicles": TABLE_HEIGHT, "#formation": FORMATION_HEIGHT}  # CSS's
        self._selected = 0  # index of the selected vehicle, by system id
        self.model_errors = 0  # messages the model failed on (shown in the status line)
        self.cpu0 = time.process_time()

    # ------------------------------------------------------------------ layout
    def compose(self) -> ComposeResult:
        yield Static(id="status")
        yield Static(id="vehicles")
        yield Static(id="formation")
        yield RichLog(id="log", max_lines=1000, wrap=False, markup=False)
        yield Footer()

    def on_mount(self) -> None:
        self.set_interval(POLL_PERIOD, self.poll_source)
        self.set_interval(VIEW_PERIOD, self.refresh_view)
        self.refresh_view()

    def on_unmount(self) -> None:
        self.source.close()

    # ------------------------------------------------------------------ data
    def poll_source(self) -> None:
        model = self.model
        for t, msg in self.source.poll():
            try:
                model.update(msg, t, trust=self.source.trust(msg.get_srcSystem()))
            except Exception:  # a value the model did not expect: counted, never a crash
                self.model_errors += 1

    def refresh_view(self) -> None:
        # closing: the screen's widgets go before the view's timer stops
        with contextlib.suppress(NoMatches):
            self._refresh_view()

    def _refresh_view(self) -> None:
        model = self.model
        now = self.source.now()
        window = model.thresholds.rate_window
        vehicles = [model.vehicles[i] for i in sorted(model.vehicles)]
        rows = [vehicle_row(v, now, window, model.depth_of(v)) for v in vehicles]
        stale = {i for i, v in enumerate(vehicles)
                 if now - v.last_heard > model.thresholds.stale_after}
        self._show("#vehicles", table_text(rows, self._selected if rows else None, stale))
        formations = model.formations()
        self._resize("#vehicles", max(TABLE_HEIGHT, 1 + len(rows)))
        self._resize("#formation", FORMATION_HEIGHT + 2 * (len(formations) - 1))
        self._show("#formation", formation_text(formations, model.alerts(now), now))
        self._write_log()
        self._show("#status", self.status_line())

    def _resize(self, widget: str, height: int) -> None:
        """A panel's height [lines], set when it changes (the fleet grew: the only layout
        change; the content updates need none)."""
        if self._heights.get(widget) != height:
            self._heights[widget] = height
            self.query_one(widget, Static).styles.height = height

    def _show(self, widget: str, content: object) -> None:
        """Update a Static only when its content changed."""
        if self._shown.get(widget) != content:
            self._shown[widget] = content
            self.query_one(widget, Static).update(content, layout=False)  # fixed sizes

    def _write_log(self) -> None:
        log = self.query_one("#log", RichLog)
        entries = self.model.log
        new = self.model.log_count - self._log_seen
        self._log_seen = self.model.log_count
        for e in list(entries)[-new:] if new > 0 else ():
            warn = e.severity <= mavlink.MAV_SEVERITY_WARNING
            stamp = time.strftime("%H:%M:%S", time.gmtime(e.t))
            log.write(Text(f"{stamp} [{e.sysid}] {e.kind:6} {e.text}",
                           style="yellow" if warn else ""))

    def status_line(self) -> str:
        src = self.source.description
        rec = f"tlog {self.tlog}" if self.tlog is not None else "no tlog"
        target = "ALL vehicles" if self.target_all else (
            f"vehicle {self.selected()}" if self.selected() is not None else "no vehicle")
        if self.source.replay:
            cmds = "commands unavailable (replay)"
        elif self.signer is None or self.signer.key_dir is None:
            cmds = "commands unavailable (no --keys)"
        else:
            cmds = f"commands signed ({self.signer.key_dir})"
        bad = self.source.malformed + self.model_errors
        return f" {src} | {rec} | target: {target} | {cmds} | {bad} malformed"

    # ------------------------------------------------------------------ commands
    def selected(self) -> int | None:
        """The system id of the selected vehicle (None before any is heard)."""
        ids = sorted(self.model.vehicles)
        return ids[min(self._selected, len(ids) - 1)] if ids else None

    def action_select(self, step: int) -> None:
        n = len(self.model.vehicles)
        self._selected = max(0, min(n - 1, self._selected + step)) if n else 0
        self.refresh_view()

    def targets(self) -> list[int]:
        if self.target_all:
            return sorted(self.model.vehicles)
        sel = self.selected()
        return [sel] if sel is not None else []

    def action_toggle_target(self) -> None:
        self.target_all = not self.target_all
        self._show("#status", self.status_line())

    def action_command(self, action: str) -> None:
        cmd = COMMANDS[action]
        targets = self.targets()
        why_not = unavailable(self.source, self.signer)
        if why_not is not None or self.signer is None:
            self.notify(f"{cmd.label}: commands unavailable ({why_not})", severity="error")
            return
        if not targets:
            self.notify(f"{cmd.label}: no vehicle selected", severity="error")
            return
        blocked = [(s, why) for s in targets if (why := self.signer.unavailable(s))]
        if blocked:
            self.notify("; ".join(f"vehicle {s}: {why}" for s, why in blocked),
                        severity="error")
            return
        who = ", ".join(str(s) for s in targets)
        if cmd.param1 is None:
            self.push_screen(ValueScreen(f"{cmd.label} for vehicle(s) {who}: d [m]?"),
                             lambda v: self._confirm(action, targets, v))
        else:
            self._confirm(action, targets, None)

    def _confirm(self, action: str, targets: list[int], value: float | None) -> None:
        cmd = COMMANDS[action]
        if cmd.param1 is None and value is None:
            return  # set d cancelled
        what = cmd.label + (f" = {value:g} m" if value is not None else "")
        who = ", ".join(str(s) for s in targets)
        self.push_screen(ConfirmScreen(f"Send {what} to vehicle(s) {who}?"),
                         lambda yes: self._send(action, targets, value) if yes else None)

    def _send(self, action: str, targets: list[int], value: float | None) -> None:
        cmd = COMMANDS[action]
        log = self.query_one("#log", RichLog)
        assert self.signer is not None  # action_command checked it
        for sysid in targets:
            why = send_signed(self.source, self.signer, sysid, action, value)
            stamp = time.strftime("%H:%M:%S", time.gmtime(self.source.now()))
            log.write(Text(f"{stamp} [{sysid}] sent   {cmd.label}"
                           + (f" {value:g}" if value is not None else "")
                           + ("" if why is None else f" (not sent: {why})"),
                           style="cyan" if why is None else "red"))
