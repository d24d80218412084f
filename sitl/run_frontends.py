"""The ground stations a ``medusa-sitl run`` starts beside itself: ``--monitor`` (the
terminal dashboard, in this terminal) and ``--web`` (the browser page).

Both are ``medusa-monitor`` processes listening on the run's GCS port, recording
``OUT/monitor.tlog`` and reading the run's keys ``OUT/keys`` (so their commands are signed
as a real ground station's). :func:`front_ends` starts what the flags ask for and stops it
with the run: the web page when the run ends (the tlog replays it), the terminal monitor
when its user closes it (the results print after, once the terminal is free), or at once
when the run fails.
"""

from __future__ import annotations

import signal
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

MONITOR_TLOG = "monitor.tlog"


def start_monitor(out: Path, gcs_port: int) -> subprocess.Popen:
    """``medusa-monitor`` on the run's GCS port, in this terminal (the progress bar is off
    meanwhile), recording ``OUT/monitor.tlog``, with the run's keys ``OUT/keys`` (read at
    the first command). Closing it (q) does not stop the run."""
    out.mkdir(parents=True, exist_ok=True)
    return subprocess.Popen([sys.executable, "-m", "medusa_onboard.monitor.cli",
                             f"udpin:127.0.0.1:{gcs_port}", "--tlog", str(out / MONITOR_TLOG),
                             "--keys", str(out / "keys")])


def start_web(out: Path, gcs_port: int, web_port: int, mission: Path) -> subprocess.Popen:
    """``medusa-monitor web`` on the run's GCS port, serving http://127.0.0.1:WEB_PORT/ for
    as long as the run lasts, recording ``OUT/monitor.tlog``, with the run's keys and the
    slots of its ``mission`` (each follower's, not the paper's triangle for all)."""
    out.mkdir(parents=True, exist_ok=True)
    return subprocess.Popen([sys.executable, "-m", "medusa_onboard.monitor.cli", "web",
                             f"udpin:127.0.0.1:{gcs_port}", "--port", str(web_port),
                             "--tlog", str(out / MONITOR_TLOG), "--keys", str(out / "keys"),
                             "--mission", str(mission)])


@dataclass
class FrontEnds:
    """The ground-station processes of one run (None: not asked for)."""

    monitor: subprocess.Popen | None = None
    web: subprocess.Popen | None = None


@contextmanager
def front_ends(out: Path, mission: Path, gcs_port: int, monitor: bool,
               web_port: int | None) -> Iterator[FrontEnds]:
    """Start the terminal monitor (``monitor``) and the web page (``web_port``: its HTTP
    port; None: no page) for a run writing ``out``; on leaving, stop the page, and wait for
    the terminal monitor to be closed (at once, by SIGTERM, when the run raised)."""
    fe = FrontEnds(start_monitor(out, gcs_port) if monitor else None,
                   start_web(out, gcs_port, web_port, mission) if web_port is not None
                   else None)
    try:
        yield fe
    except BaseException:
        if fe.monitor is not None:  # give the terminal back before the error is printed
            fe.monitor.terminate()
            fe.monitor.wait(10)
        raise
    finally:
        if fe.web is not None:  # the page stops with the run (OUT/monitor.tlog replays it)
            fe.web.send_signal(signal.SIGINT)
            fe.web.wait(10)
    if fe.monitor is not None:
        fe.monitor.wait()  # the monitor owns the terminal: the results print once it is closed
