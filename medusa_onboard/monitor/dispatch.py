"""Sending one command from a ground station view (terminal or web), the same signed path.

:func:`unavailable` says why a view cannot command at all (a replay; no ``--keys``);
:func:`send_signed` encodes the command with the vehicle's key
(:class:`~medusa_onboard.monitor.commands.CommandSigner`) and sends it to that vehicle only
(``source.send_command``). Both views ask for a confirmation before calling it.
"""

from __future__ import annotations

from typing import Protocol

from medusa_onboard.monitor.commands import CommandSigner, CommandUnavailable


class CommandSource(Protocol):
    replay: bool

    def send_command(self, sysid: int, frame: bytes) -> str | None: ...


def unavailable(source: CommandSource, signer: CommandSigner | None) -> str | None:
    """None when commands can be sent at all, else why not (``replay``, ``no --keys DIR``)."""
    if source.replay:
        return "replay"
    if signer is None or signer.key_dir is None:
        return "no --keys DIR"
    return None


def send_signed(source: CommandSource, signer: CommandSigner, sysid: int, action: str,
                value: float | None = None) -> str | None:
    """Sign ``action`` (a key of :data:`~medusa_onboard.monitor.commands.COMMANDS`; ``value``
    set_d's d [m]) for vehicle ``sysid`` and send it; None when it went, else why not."""
    try:
        frame = signer.encode(sysid, action, value)
    except CommandUnavailable as e:
        return str(e)
    return source.send_command(sysid, frame)
