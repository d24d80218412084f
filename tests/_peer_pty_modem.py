"""The modem end of a pty, run as its own process (stdlib only; driven by tests/modem_peers.py).

Why a process: the serial tests time what the driver does on the line. A peer inside the
test's event loop stamps bytes only when that loop gets round to it (a stall of the test
process moves the stamps), and a blocking read of the pty master there can hang the loop
for good (the master reports readable on a hang-up, the driver reopens the slave before
the read, the read blocks and the driver, on the same loop, never writes). Here the master
is non-blocking and in a process of its own, and every chunk is stamped with
``time.monotonic()`` (CLOCK_MONOTONIC, the clock of the test's MonotonicClock) as soon as
the read returns.

The pty is the highest of a few opened at once (:func:`open_pty`). The peer keeps a slave
fd open, as a real device exists whether or not someone has it open: the master then never
sees a hang-up while the driver closes and reopens the port. Should it still get one (EIO),
it stops polling the master for 20 ms instead of spinning.

Protocol, one JSON object per line:
  stdout  {"ev": "ready", "slave": "/dev/pts/N"}
          {"ev": "rx", "t": <monotonic s>, "hex": <bytes read>}
          {"ev": "wrote", "id": <n>, "t": <monotonic s just before the first os.write>}
          {"ev": "unplugged"}                          (then the peer exits)
  stdin   {"op": "write", "id": <n>, "hex": <bytes>}
          {"op": "unplug"}                             close the pty: the device disappears
          end of file                                  exit
"""

from __future__ import annotations

import errno
import json
import os
import select
import sys
import time
import tty

MUTE = 0.02  # after EIO (no slave open) the master is not polled for this long [s]
BATCH = 8  # ptys opened to keep the highest-numbered one (see open_pty)


def open_pty() -> tuple[int, int]:
    """A pty whose number is unlikely to have been freed a moment ago.

    The kernel hands out the lowest free /dev/pts number, so a plain openpty() tends to get
    the one another process has just closed. Something elsewhere may still be retrying that
    path (a driver's reopen loop in a concurrent test run, a stale symlink) and would open
    our pty and talk on our line: seen as HEARTBEATs arriving from nowhere. So open a few
    and keep the highest.
    """
    pairs = [os.openpty() for _ in range(BATCH)]
    pairs.sort(key=lambda p: int(os.ttyname(p[1]).rsplit("/", 1)[1]))
    keep = pairs.pop()
    for fds in pairs:
        for fd in fds:
            os.close(fd)
    return keep


def emit(obj: dict[str, object]) -> None:
    sys.stdout.write(json.dumps(obj) + "\n")
    sys.stdout.flush()


def main() -> int:
    master, slave = open_pty()
    tty.setraw(slave)
    os.set_blocking(master, False)
    emit({"ev": "ready", "slave": os.ttyname(slave)})

    stdin = sys.stdin.fileno()
    poller = select.poll()
    poller.register(stdin, select.POLLIN)
    inbuf = b""
    outbox = bytearray()  # bytes the slave's input queue could not take yet
    muted_until = 0.0  # monotonic time until which the master is not polled
    master_mask = -1

    while True:
        now = time.monotonic()
        want = 0 if now < muted_until else select.POLLIN | (select.POLLOUT if outbox else 0)
        if want != master_mask:
            if want:
                poller.register(master, want)
            elif master_mask > 0:
                poller.unregister(master)
            master_mask = want
        timeout_ms = max(1, int((muted_until - now) * 1000) + 1) if not want else None
        for fd, ev in poller.poll(timeout_ms):
            if fd == master:
                if ev & (select.POLLIN | select.POLLHUP | select.POLLERR):
                    try:
                        data = os.read(master, 65536)
                    except BlockingIOError:  # EAGAIN: spurious wake-up
                        data = b""
                    except OSError as e:
                        if e.errno != errno.EIO:
                            raise
                        muted_until = time.monotonic() + MUTE  # no slave open: look later
                        data = b""
                    if data:
                        emit({"ev": "rx", "t": time.monotonic(), "hex": data.hex()})
                if outbox and ev & select.POLLOUT:
                    try:
                        del outbox[: os.write(master, outbox)]
                    except BlockingIOError:
                        pass
                    except OSError as e:
                        if e.errno != errno.EIO:
                            raise
                        muted_until = time.monotonic() + MUTE
                continue
            chunk = os.read(stdin, 65536)
            if not chunk:
                return 0
            inbuf += chunk
            while b"\n" in inbuf:
                line, inbuf = inbuf.split(b"\n", 1)
                cmd = json.loads(line)
                if cmd["op"] == "write":
                    data = bytes.fromhex(cmd["hex"])
                    t = time.monotonic()
                    if not outbox:
                        try:
                            data = data[os.write(master, data) :]
                        except BlockingIOError:  # EAGAIN: the rest goes on POLLOUT
                            pass
                        except OSError as e:
                            if e.errno != errno.EIO:
                                raise
                            muted_until = time.monotonic() + MUTE
                    outbox += data
                    emit({"ev": "wrote", "id": cmd["id"], "t": t})
                elif cmd["op"] == "unplug":
                    os.close(master)
                    os.close(slave)
                    emit({"ev": "unplugged"})
                    return 0
                else:
                    raise ValueError(f"unknown command {cmd!r}")


if __name__ == "__main__":
    sys.exit(main())
