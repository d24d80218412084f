"""The SITL run token: what tells the processes of one ``medusa-sitl run`` from any other.

``medusa-sitl run`` puts a fresh random :data:`TOKEN_LEN`-byte token, as hex, in
:data:`RUN_TOKEN_ENV` for the world and every daemon it starts (and restarts); a process's
environment is readable by its own user only, like a 0600 file. Where it is used:

- the simulated modem's hello to the world's acoustic relay carries it
  (:mod:`medusa_onboard.links.modem.simulated`);
- the HIL link signs every frame, both ways, with MAVLink 2 signing under
  :func:`hil_key` (:class:`HilAuth`): the world takes thruster answers only from the
  daemon it started, the daemon sensors only from its world, even from a process that
  took the other end's port.

Without the variable (tests, a hand-started world) nothing is signed or checked, as before.
"""

from __future__ import annotations

import hashlib
import os
import time
from collections.abc import Callable

from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.links.signing import FrameVerifier, Verdict, setup_signing, unix_to_timestamp

RUN_TOKEN_ENV = "MEDUSA_SITL_TOKEN"
TOKEN_LEN = 16


def run_token() -> bytes | None:
    """The run's token from :data:`RUN_TOKEN_ENV` (None: not set, e.g. outside a run);
    ValueError if it is not :data:`TOKEN_LEN` bytes of hex."""
    text = os.environ.get(RUN_TOKEN_ENV)
    if not text:
        return None
    try:
        token = bytes.fromhex(text)
    except ValueError:
        raise ValueError(f"{RUN_TOKEN_ENV}: not hex") from None
    if len(token) != TOKEN_LEN:
        raise ValueError(f"{RUN_TOKEN_ENV}: {len(token)} bytes, expected {TOKEN_LEN}")
    return token


def hil_key(token: bytes) -> bytes:
    """The HIL link's 32-byte signing key of a run token (never the token itself on the
    wire)."""
    return hashlib.sha256(b"medusa-sitl-hil\x00" + token).digest()


class HilAuth:
    """One HIL end's signing: every frame ``mav`` packs is signed on ``link_id``; frames
    received are checked (signature, then replay: a restarted peer is a new stream within
    60 s of the clock). :meth:`fresh` moves the next stamp up to the clock (call it once a
    step: pymavlink adds only 1 per frame, and a peer restarted later would take a stamp
    far behind the clock for a replay)."""

    def __init__(self, token: bytes, mav: mavlink.MAVLink, link_id: int,
                 clock: Callable[[], float] = time.time) -> None:
        key = hil_key(token)
        self._mav = mav
        self._clock = clock
        setup_signing(mav, key, link_id, clock=clock)
        self.verifier = FrameVerifier(key, clock=clock)

    def fresh(self) -> None:
        self._mav.signing.timestamp = max(self._mav.signing.timestamp,
                                          unix_to_timestamp(self._clock()))

    def ok(self, m: mavlink.MAVLink_message) -> bool:
        """The frame of ``m`` is signed by the other end of this run's link, and new."""
        return self.verifier.check(bytes(m.get_msgbuf())) is Verdict.OK


def hil_auth(mav: mavlink.MAVLink, link_id: int) -> HilAuth | None:
    """:class:`HilAuth` with the run's token, None outside a run."""
    token = run_token()
    return None if token is None else HilAuth(token, mav, link_id)
