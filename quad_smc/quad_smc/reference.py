"""The reference trajectory of Section IV.

The paper: unit steps on x and y, z a ramp to 15 m over 0-50 s, yaw 0, "takes off from
(0,0,0), passes the waypoint (15,1,1), returns to (5,0,0)". The triples only make sense
as (z, x, y): x_d = y_d = 1 m from t = 0, z_d ramps to 15 m at 50 s, then descends to 5 m
while x and y return to 0 (all of it configuration, `controller.reference`).
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ReferencePoint:
    """Desired x, y, z, psi with first and second time derivatives."""

    position: tuple   # (x_d, y_d, z_d)
    velocity: tuple
    acceleration: tuple
    yaw: float
    yaw_rate: float = 0.0
    yaw_acceleration: float = 0.0


class Reference:
    def __init__(self, config: dict):
        self.x = float(config['x_m'])
        self.y = float(config['y_m'])
        self.climb_to = float(config['climb_to_m'])
        self.climb_s = float(config['climb_s'])
        self.descend_to = float(config['descend_to_m'])
        self.descend_s = float(config['descend_s'])
        self.return_xy_at = float(config['return_xy_at_s'])
        self.yaw = float(config['yaw_rad'])
        if self.climb_s <= 0 or self.descend_s <= 0:
            raise ValueError('controller.reference: climb_s and descend_s must be positive')

    def at(self, t: float) -> ReferencePoint:
        if t < self.climb_s:
            z, zd = self.climb_to * t / self.climb_s, self.climb_to / self.climb_s
        elif t < self.climb_s + self.descend_s:
            rate = (self.descend_to - self.climb_to) / self.descend_s
            z, zd = self.climb_to + rate * (t - self.climb_s), rate
        else:
            z, zd = self.descend_to, 0.0
        on = t < self.return_xy_at
        return ReferencePoint(position=(self.x if on else 0.0, self.y if on else 0.0, z),
                              velocity=(0.0, 0.0, zd), acceleration=(0.0, 0.0, 0.0),
                              yaw=self.yaw)
