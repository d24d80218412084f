"""The mission's ``[ranging]`` table: the tdma settings, which scheme, and its own tables.

``scheme`` picks how K followers share the channel (:mod:`~medusa_onboard.acoustics.schemes`):

* ``"tdma"`` (default, the paper's): the fields of
  :class:`~medusa_onboard.acoustics.ranging.RangingConfig`, one schedule shared by every
  follower (slot ``j`` belongs to follower ``j mod K``);
* ``"broadcast"``: ``[ranging.broadcast]``
  (:class:`~medusa_onboard.acoustics.schemes.BroadcastConfig`);
* ``"owtt"``: ``[ranging.owtt]`` (:class:`~medusa_onboard.acoustics.owtt_schedule.OwttConfig`).

One place for each parameter: the leaders' ids, the sound speed and the longest valid
range are the table's own (``leaders``, ``sound_speed``, ``max_range``) and are copied into
the chosen scheme's table's ``timing``; writing them there as well is refused. The followers'
order of ``[ranging.owtt]`` is the fleet's (the plan sets it from ``[fleet]``).
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, model_validator

from medusa_onboard.acoustics.owtt_schedule import OwttConfig
from medusa_onboard.acoustics.ranging import RangingConfig
from medusa_onboard.acoustics.schemes import BroadcastConfig

SCHEMES = ("tdma", "broadcast", "owtt")
_SHARED = ("leaders", "sound_speed", "max_range")  # the table's, copied into each timing


def _same(v: Any) -> Any:
    return tuple(v) if isinstance(v, list | tuple) else v


class RangingPlan(RangingConfig):
    """``[ranging]``: tdma's fields (:class:`RangingConfig`) plus the scheme and its tables."""

    scheme: Literal["tdma", "broadcast", "owtt"] = Field(
        "tdma", description="how the followers share the channel: 'tdma' (the paper's "
        "time-multiplexed exchanges), 'broadcast' (one ping per follower, every leader "
        "replies after its own delay), 'owtt' (the leaders transmit on a schedule, the "
        "followers listen)")
    broadcast: BroadcastConfig = Field(default_factory=BroadcastConfig,
                                       description="scheme 'broadcast'")
    owtt: OwttConfig = Field(default_factory=OwttConfig, description="scheme 'owtt'")

    @model_validator(mode="before")
    @classmethod
    def _share(cls, data: Any) -> Any:
        """Copy ``leaders``, ``sound_speed``, ``max_range`` into the chosen scheme's table's
        ``timing`` (refused when written there); the other scheme tables are not used and
        keep their defaults (a tdma ``max_range`` of 1100 m need not fit an owtt slot)."""
        if not isinstance(data, dict):
            return data
        data = dict(data)
        name = data.get("scheme", "tdma")
        sub = data.get(name)
        if name not in ("broadcast", "owtt") or not isinstance(sub, dict | None):
            return data  # tdma, or a model already (a copy), or bad input pydantic names
        timing = dict((sub or {}).get("timing", {}))
        for k in _SHARED:
            own = data.get(k, cls.model_fields[k].default)
            if k in timing and _same(timing[k]) != _same(own):
                raise ValueError(f"{name}.timing.{k} is ranging.{k}: set it there once")
            timing[k] = own
        data[name] = {**(sub or {}), "timing": timing}
        return data

    def with_followers(self, followers: tuple[int, ...]) -> RangingPlan:
        """This table with the fleet's followers as owtt's status-slot order."""
        return self.model_copy(update={"owtt": self.owtt.model_copy(
            update={"followers": tuple(followers)})})
