"""The reference trajectory of Section IV.

The paper: unit steps on x and y, z a ramp to 15 m over 0-50 s, yaw 0, "takes off from
(0,0,0), passes the waypoint (15,1,1), returns to (5,0,0)". The triples only make sense
as (z, x, y): x_d = y_d = 1 m from t = 0, z_d ramps to 15 m at 50 s, then descends to 5 m
while x and y return to 0 (all of it configuration, `controller.reference`).

The controller's kernel takes a reference as its 12 numbers (`reference_values`, in the
order of REFERENCE_NAMES); `Reference.values` gives them without building the point.
"""
from __future__ import annotations

from dataclasses import dataclass

#: The numbers of a reference point in the order the controller's kernel takes them.
REFERENCE_NAMES = ('x_d', 'y_d', 'z_d', 'xdot_d', 'ydot_d', 'zdot_d', 'xdd_d', 'ydd_d', 'zdd_d',
                   'yaw', 'yaw_rate', 'yaw_acceleration')


@dataclass(frozen=True)
class ReferencePoint:
    """Desired x, y, z, psi with first and second time derivatives."""

    position: tuple   # (x_d, y_d, z_d)
    velocity: tuple
    acceleration: tuple
    yaw: float
    yaw_rate: float = 0.0
    yaw_acceleration: float = 0.0


def reference_values(point) -> tuple:
    """The 12 numbers of a reference point (REFERENCE_NAMES) as Python floats; `point` is a
    ReferencePoint or anything with its attributes."""
    (x, y, z), (xd, yd, zd), (xdd, ydd, zdd) = point.position, point.velocity, point.acceleration
    return tuple(float(v) for v in (x, y, z, xd, yd, zd, xdd, ydd, zdd, point.yaw,
                                    point.yaw_rate, point.yaw_acceleration))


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
        x, y, z, xd, yd, zd, xdd, ydd, zdd, yaw, yaw_rate, yaw_acceleration = self.values(t)
        return ReferencePoint(position=(x, y, z), velocity=(xd, yd, zd),
                              acceleration=(xdd, ydd, zdd), yaw=yaw, yaw_rate=yaw_rate,
                              yaw_acceleration=yaw_acceleration)

    def values(self, t: float) -> tuple:
        """The 12 numbers of `at(t)` (REFERENCE_NAMES), as Python floats."""
        if t < self.climb_s:
            z, zd = self.climb_to * t / self.climb_s, self.climb_to / self.climb_s
        elif t < self.climb_s + self.descend_s:
            rate = (self.descend_to - self.climb_to) / self.descend_s
            z, zd = self.climb_to + rate * (t - self.climb_s), rate
        else:
            z, zd = self.descend_to, 0.0
        on = t < self.return_xy_at
        return (self.x if on else 0.0, self.y if on else 0.0, float(z), 0.0, 0.0, float(zd),
                0.0, 0.0, 0.0, self.yaw, 0.0, 0.0)
