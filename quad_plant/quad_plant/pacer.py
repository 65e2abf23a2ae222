"""Realtime pacing of the plant (docs/protocol.md "Realtime"). Plain Python, no ROS: the plant
node (quad_plant.node) calls these on its wall timer; the clock is injected (`clock()` in
seconds, time.monotonic by default).

The rule (RealtimePacer): step k is due at wall time t0 + k/rate_hz, t0 the wall time of step
0. On each timer tick the plant takes every step that is due, back to back, up to
`max_catch_up_steps`; when more are due, it takes `max_catch_up_steps` and the rest are
slipped: the schedule moves later by them, and sim time runs late by them from then on.
The bound: sim time is never more than max_catch_up_steps behind wall time except for
slipped steps, which are counted (`slipped_steps`) and reported (`sim_lag_ms`: wall time
since step 0 minus the sim time of the latest step, against the original t0, so the slipped
steps stay in it; `max_sim_lag_ms` its worst).

OverloadMonitor turns the 1 Hz health into an early warning (an `overload` event) when the
machine is not keeping up; CommandHoldLimit ends a realtime flight whose controller went
silent before the held command loses the vehicle.
"""
from __future__ import annotations

import math
import time

__all__ = ['RealtimePacer', 'OverloadMonitor', 'CommandHoldLimit']


class RealtimePacer:
    """How many steps to take on each wall-timer tick."""

    def __init__(self, rate_hz: float, max_catch_up_steps: int, clock=time.monotonic):
        if max_catch_up_steps < 1:
            raise ValueError(f'max_catch_up_steps must be >= 1, got {max_catch_up_steps!r}')
        self.rate_hz = float(rate_hz)
        self.max_catch_up_steps = int(max_catch_up_steps)
        self.clock = clock
        self.t0: float | None = None      # wall time of step 0 (the original anchor)
        self.step = 0                     # the latest step taken
        self.slipped_steps = 0
        self.sim_lag_s = self.max_sim_lag_s = 0.0

    def start(self):
        """Step 0 is published now."""
        self.t0 = self.clock()

    def due(self) -> int:
        """The number of steps to take now (0 when the next step is not due yet); they count
        as taken."""
        now = self.clock()
        # Steps due since step 0: never one before its time. (The wall timer's ticks come after
        # the schedule of t0, never before it: it was created just after t0, and rcl keeps its
        # phase when it skips periods; measured, 2000 ticks at 200 Hz all took one step each,
        # where counting a step due from half a period early made pairs and empty ticks.)
        # 1e-6 of a step: the float rounding of a tick exactly on time.
        wall_steps = math.floor((now - self.t0) * self.rate_hz + 1e-6)
        behind = wall_steps - self.slipped_steps - self.step
        if behind > self.max_catch_up_steps:
            self.slipped_steps += behind - self.max_catch_up_steps
            behind = self.max_catch_up_steps
        n = max(behind, 0)
        self.step += n
        self.sim_lag_s = (now - self.t0) - self.step / self.rate_hz
        self.max_sim_lag_s = max(self.max_sim_lag_s, self.sim_lag_s)
        return n

    @property
    def sim_lag_ms(self) -> float:
        return self.sim_lag_s * 1e3

    @property
    def max_sim_lag_ms(self) -> float:
        return self.max_sim_lag_s * 1e3


class OverloadMonitor:
    """Called at each 1 Hz health (step k, the counters so far): a warning when, since the
    previous call, more than `late_fraction` of the commands were held late or steps slipped.
    The first at once, then at most one every `every_s` of sim time. The first `startup_s`
    of sim time are start-up (first calls, caches, discovery settling: measured 26 of the
    first 200 commands late in a flight that then kept up), not a verdict on the machine."""

    def __init__(self, rate_hz: float, late_fraction: float = 0.10, every_s: float = 5.0,
                 startup_s: float = 1.0):
        self.late_fraction = float(late_fraction)
        self.every_steps = int(round(every_s * rate_hz))
        self.startup_steps = int(round(startup_s * rate_hz))
        self.last = (0, 0, 0)             # (step, late_commands, slipped_steps) of the last call
        self.warned_at: int | None = None  # step of the last warning

    def check(self, step: int, late_commands: int, slipped_steps: int,
              sim_lag_ms: float) -> str | None:
        """The warning's detail, or None."""
        commands = step - self.last[0]
        late = late_commands - self.last[1]
        slipped = slipped_steps - self.last[2]
        self.last = (step, late_commands, slipped_steps)
        if step <= self.startup_steps or not (late > self.late_fraction * commands
                                               or slipped > 0):
            return None
        if self.warned_at is not None and step - self.warned_at < self.every_steps:
            return None
        self.warned_at = step
        return (f'the machine is not keeping up with realtime: {late} of the last {commands} '
                f'commands held late, sim time {sim_lag_ms:.1f} ms behind wall, '
                f'{slipped_steps} steps slipped so far')


class CommandHoldLimit:
    """Consecutive steps left without their own command (the last one held), from step 0 on:
    the controller is ready before step 0."""

    def __init__(self, limit_steps: int):
        self.limit_steps = int(limit_steps)
        self.held = 0

    def left(self, held: bool) -> bool:
        """The plant leaves a step, its command held (True) or not; True when the limit is
        reached (the flight ends)."""
        self.held = self.held + 1 if held else 0
        return self.held >= self.limit_steps
