"""What the driver sets on an EvoLogics modem at every (re)connection, and reads back.

Each setting is written (``AT!<key><value>``, ``AT@ZX1``) and read back (``AT?<key>``);
a value read that is not the value asked is a configuration problem, not a link one:
:class:`ModemSettingsError` names the setting, the value asked and the value read (the
daemon exits with the config code when it happens at start).
"""

from __future__ import annotations

from dataclasses import dataclass

from medusa_onboard.links.modem.configs import EvologicsModemConfig
from medusa_onboard.links.modem.evologics import at
from medusa_onboard.links.modem.evologics.session import AtSession


class ModemSettingsError(ValueError):
    """A setting read back from the modem is not the one asked."""


@dataclass(frozen=True, slots=True)
class Setting:
    name: str
    key: str
    value: int
    sigil: str = "!"
    config_key: str | None = None
    """The modem config key the value comes from (None: fixed by the driver)."""

    @property
    def command(self) -> str:
        return f"AT{self.sigil}{self.key}{self.value}"

    @property
    def origin(self) -> str:
        where = "set by the driver" if self.config_key is None else f"modem.{self.config_key}"
        return f"{where}, {self.command}"


def wanted(cfg: EvologicsModemConfig) -> list[Setting]:
    """The settings ranging needs, in the order they are written."""
    return [
        Setting("local address", "AL", cfg.local_address, config_key="local_address"),
        Setting("sound speed [m/s]", "CA", cfg.sound_speed, config_key="sound_speed"),
        Setting("source level", "L", cfg.source_level, config_key="source_level"),
        Setting("extended notifications (SENDEND, RECVEND)", "ZX", 1, "@"),
    ]


def _as_int(text: str) -> int | None:
    t = text.strip()
    return int(t) if t.lstrip("-").isdigit() else None


async def read_int(session: AtSession, key: str) -> tuple[int | None, str, float, float]:
    """``AT?<key>``: (the value as an integer or None, as text, host time written,
    host time answered)."""
    answer, t_sent, t_recv = await session.request(at.Read(key))
    text = answer.text if isinstance(answer, at.Value) else type(answer).__name__
    return _as_int(text), text, t_sent, t_recv


async def configure(session: AtSession, cfg: EvologicsModemConfig) -> None:
    """Write and read back every :func:`wanted` setting; raises
    :class:`ModemSettingsError` on a mismatch and ``CommandFailed`` when the modem does not
    answer or refuses a command."""
    for s in wanted(cfg):
        await session.request(at.Write(s.key, str(s.value), s.sigil))
        value, text, _, _ = await read_int(session, s.key)
        if value != s.value:
            raise ModemSettingsError(
                f"EvoLogics modem at {cfg.where}: {s.name} ({s.origin}) asked {s.value}, "
                f"read back {text!r} (AT?{s.key})")
