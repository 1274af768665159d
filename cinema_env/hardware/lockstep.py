"""Simulated time shared by a `HardwareRunner`, its MAVLink links and lockstep vehicles.

With ``vehicle_sim --lockstep`` the simulated vehicle integrates its physics exactly up to the
time stamped on each SET_ATTITUDE_TARGET (and no further), then reports telemetry stamped with
that time. A `LockstepClock` is that time: the links stamp setpoints with it
(`MavlinkConfig.setpoint_clock`), the runner reads it as its shot clock and, instead of
sleeping until a control tick, calls `LockstepClock.wait_until`, which moves the clock to the
tick and waits (in wall time) until every vehicle has reported telemetry at it. A flight then
takes the same control steps however loaded the machine is: the vehicle never runs on while the
policy computes.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Protocol

from cinema_env.hardware.link import LinkLostError


class TimedVehicleLink(Protocol):
    """A link that reports the vehicle's clock of its latest telemetry (`MavlinkLink`)."""

    def vehicle_time_ms(self) -> int | None: ...


class LockstepClock:
    """A clock (s) that moves only when told to.

    `start_s` must lie beyond any vehicle's own boot time (the vehicle's clock jumps forward
    to the first stamp; the default is about 28 hours).
    """

    def __init__(self, links: Sequence[TimedVehicleLink] = (), start_s: float = 100_000.0,
                 timeout_s: float = 10.0) -> None:
        self.links = list(links)
        self.timeout_s = timeout_s
        self._now_s = start_s

    def __call__(self) -> float:
        """The simulated time now (s)."""
        return self._now_s

    def wait_until(self, time_s: float) -> None:
        """Move the clock to `time_s` and wait until every link's vehicle reports telemetry at
        that time (ms resolution); `LinkLostError` after `timeout_s` of wall time."""
        self._now_s = max(self._now_s, time_s)
        target_ms = round(self._now_s * 1000)
        deadline = time.monotonic() + self.timeout_s
        while True:
            behind = [
                i for i, link in enumerate(self.links)
                if (link.vehicle_time_ms() or 0) < target_ms
            ]
            if not behind:
                return
            if time.monotonic() > deadline:
                raise LinkLostError(
                    f"lockstep: vehicles {behind} did not reach t = {self._now_s:.3f} s "
                    f"in {self.timeout_s} s"
                )
            time.sleep(0.0005)
