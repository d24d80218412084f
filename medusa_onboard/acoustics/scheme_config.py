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
the chosen scheme's table's ``timing``; writing them there as well is refused. The
tables of the schemes not chosen keep their own values (a tdma mission with
``max_range = 1100`` is not refused for owtt's 1 s slot, which that range would not
fit). The followers' order of ``[ranging.owtt]`` is the fleet's (the plan sets it from ``[fleet]``).
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, model_validator

from medusa_onboard.acoustics.owtt_schedule import OwttConfig
from medusa_onboard.acoustics.ranging import RangingConfig
from medusa_onboard.acoustics.schemes import BroadcastConfig

SCHEMES = ("tdma", "broadcast", "owtt")
_SHARED = ("leaders", "sound_speed", "max_range")  # the table's, copied into each timing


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
        ``timing`` (refused when written there differently)."""
        if not isinstance(data, dict):
            return data
        data = dict(data)
        shared = {k: data[k] for k in _SHARED if k in data}
        for name in ("broadcast", "owtt"):
            sub = data.get(name, {})
            if not isinstance(sub, dict):
                continue  # a model already (a copy), or bad input pydantic names
            timing = dict(sub.get("timing", {}))
            for k in _SHARED:
                if k not in shared or data.get("scheme", "tdma") != name:
                    continue  # an unused table keeps its own (a dump of this one too)
                if k in timing and timing[k] != shared[k]:
                    raise ValueError(f"{name}.timing.{k} is ranging.{k}: set it there once")
                timing[k] = shared[k]
            data[name] = {**sub, "timing": timing}
        return data

    def with_followers(self, followers: tuple[int, ...]) -> RangingPlan:
        """This table with the fleet's followers as owtt's status-slot order."""
        return self.model_copy(update={"owtt": self.owtt.model_copy(
            update={"followers": tuple(followers)})})
