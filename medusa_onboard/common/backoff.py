"""Reopening a device that vanished: the config keys and the exponential back-off.

Every link whose device can disappear and come back (a serial modem, a CAN interface, the
serial line to the low-level controller) retries with the same rule: wait
``reopen_initial`` seconds, doubling after each failure up to ``reopen_max``, and start
again from ``reopen_initial`` once the device worked.
"""

from __future__ import annotations

from pydantic import Field, model_validator

from medusa_onboard.common.config import Model


class Backoff:
    """Exponential back-off: ``initial``, doubling up to ``maximum`` [s]; reset on success."""

    def __init__(self, initial: float, maximum: float) -> None:
        self.initial = initial
        self.maximum = maximum
        self.delay = initial

    def next(self) -> float:
        """The delay to wait now [s]; the following one doubles."""
        d = self.delay
        self.delay = min(self.maximum, self.delay * 2.0)
        return d

    def reset(self) -> None:
        self.delay = self.initial


class ReopenConfig(Model):
    """The reopen keys of a link config (mixed into the serial, CAN and hardware configs)."""

    reopen_initial: float = Field(0.5, gt=0.0, description="first reopen back-off [s]")
    reopen_max: float = Field(10.0, gt=0.0, description="largest reopen back-off [s]")

    @model_validator(mode="after")
    def _check_backoff(self) -> ReopenConfig:
        if self.reopen_max < self.reopen_initial:
            raise ValueError("reopen_max must be >= reopen_initial")
        return self

    def backoff(self) -> Backoff:
        """A fresh back-off with these delays."""
        return Backoff(self.reopen_initial, self.reopen_max)
