"""Who holds a UDP port: the answer to "address already in use", from ``/proc`` (Linux).

:func:`port_in_use` tries to bind a port the way the run will (UDP, the given host);
:func:`holder` names the process bound to it, read from ``/proc/net/udp`` (the socket's
inode) and ``/proc/PID/fd`` (which process has that inode open): ``pid 1234
(python3 -m sitl.multiprocess.world_process ...)``. Processes of another user may be
unreadable: the answer is then None and the message names the port alone. Standard
library only; reads, never writes.
"""

from __future__ import annotations

import errno
import os
import socket
from pathlib import Path


def port_in_use(port: int, host: str = "127.0.0.1") -> bool:
    """True when ``host:port`` cannot be bound for UDP because something holds it."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind((host, port))
    except OSError as e:
        return e.errno == errno.EADDRINUSE
    finally:
        s.close()
    return False


def _inodes(port: int) -> set[str]:
    """Inodes of the UDP sockets bound to ``port`` (any address, IPv4 and IPv6)."""
    found: set[str] = set()
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            f = line.split()
            if len(f) > 9 and int(f[1].rsplit(":", 1)[1], 16) == port:
                found.add(f[9])
    return found


def holder(port: int) -> str | None:
    """``pid N (command line)`` of a process holding UDP ``port``, or None if /proc does
    not tell (not Linux, another user's process, or nobody)."""
    inodes = {f"socket:[{i}]" for i in _inodes(port)}
    if not inodes:
        return None
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            fds = os.listdir(f"/proc/{pid}/fd")
            if not any(os.readlink(f"/proc/{pid}/fd/{fd}") in inodes for fd in fds):
                continue
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace")
        except OSError:  # gone meanwhile, or not ours to read
            continue
        return f"pid {pid} ({' '.join(cmd.replace(chr(0), ' ').split())[:120]})"
    return None


def in_use_message(port: int, host: str = "127.0.0.1") -> str:
    """``UDP host:port is in use by pid N (...)`` (or ``... is in use``, holder unknown)."""
    who = holder(port)
    return f"UDP {host}:{port} is in use" + (f" by {who}" if who else "")
