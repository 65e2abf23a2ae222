"""The observer interface (README.md "Your own observer"): a plain Python class, no ROS needed.

    class MyObserver(Observer):
        def __init__(self, config: dict, dt: float): ...
        def reset(self, y0, u0): ...                   # first measurement (6,), control U1..U4
        def step(self, y, u_prev, dt) -> np.ndarray:   # paper-order estimate (12,)
        def diagnostics(self) -> dict[str, float]:     # optional

`config` is the observer's own configuration section plus `vehicle` (the nominal model's
parameters, `vehicle_params(config['vehicle'])`), `rate_hz`, `sensor` (the plant's noise
section: variance, hold), `name` and `seed` (registry.observer_config). Optional hooks:
`report(kind, detail)` queues an event the host publishes on /diagnostics; the host sets
`start_step` (the graph step of the first step) before reset().

Live changes (`quad set NAME.KEY=VALUE`, docs/configuration.md "ROS parameters"): the node
calls `reconfigure(changes)` between two steps with new values of keys of the observer's own
section ({key: value}). The hook validates them as the constructor does and recomputes what
depends on them, all or nothing: a ValueError (the reason) leaves the observer as it was.
The base class's hook takes the keys the class lists in `live_keys` and asks the class's
`_live_settings(config)` for the attributes they set; a class that lists none, or has no
hook at all, refuses live changes (its parameters are read-only).

step() integrates over the `dt` it is given, not the constructor's: in lockstep they are the
same, but in realtime a node that fell behind skips stale steps and steps once over the gap
with dt = gap / rate_hz (up to run.realtime.max_gap_steps; beyond, the host resets the core;
quad_observers.host.ObserverHost.step). The host then advances `start_step` by the steps
skipped, so start_step + the steps since reset() stays the graph step of the current step;
a core that acts at particular graph steps (the EKF renews its noise states at each sensor
hold) must still expect a gap to step over one.
"""
from __future__ import annotations

import math

import numpy as np

from quad_msgs_py.parameters import LiveChangeRefused, apply_live_settings


class ObserverInputError(ValueError):
    """A measurement or control of the wrong shape or with non-finite values."""


def check_vector(name: str, value, size: int) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.shape != (size,):
        raise ObserverInputError(f'{name} must have shape ({size},), got {array.shape}')
    # A finite sum means every element is finite (an inf or nan makes the sum inf or nan);
    # only a non-finite sum (or one that overflowed) needs the elementwise check.
    if not math.isfinite(sum(array.tolist())) and not np.all(np.isfinite(array)):
        raise ObserverInputError(f'{name} must be finite, got {array.tolist()}')
    return array


def config_numbers(config: dict, key: str, size: int | None = None, *, positive=False,
                   nonnegative=False):
    """A number (size None) or a list of `size` numbers from an observer's configuration:
    present, numeric (not bool), finite, and positive / non-negative if asked. A ValueError
    naming `<observer>.<key>` otherwise."""
    where = f"{config.get('name', 'observer')}.{key}"
    if key not in config:
        raise ValueError(f'{where} is missing from the configuration')
    value = config[key]
    items = [value] if size is None else value
    numeric = isinstance(items, (list, tuple)) and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in items)
    out = [float(v) for v in items] if numeric else []
    ok = numeric and (size is None or len(out) == size) and all(math.isfinite(v) for v in out)
    ok = ok and not (positive and min(out) <= 0) and not (nonnegative and min(out) < 0)
    if not ok:
        what = 'a number' if size is None else f'{size} numbers'
        kind = ', positive' if positive else (', non-negative' if nonnegative else '')
        raise ValueError(f'{where} must be {what} (finite{kind}), got {value!r}')
    return out[0] if size is None else out


def live_keys_of(cls) -> tuple:
    """The own-section keys a class takes in flight: its `live_keys`; () without a hook."""
    if not callable(getattr(cls, 'reconfigure', None)):
        return ()
    return tuple(getattr(cls, 'live_keys', ()) or ())


def reconfigure(core, changes: dict) -> None:
    """core.reconfigure(changes), or LiveChangeRefused naming the class without the hook."""
    hook = getattr(core, 'reconfigure', None)
    if not callable(hook):
        cls = type(core)
        raise LiveChangeRefused(f'{cls.__module__}.{cls.__qualname__} has no reconfigure hook: '
                                'its parameters cannot change in flight (README.md "Your own '
                                'observer")')
    hook(dict(changes))


class Observer:
    """Base class with the input checks; subclasses implement _reset and _step."""

    #: True for the diagnostic truth oracle, which is fed the true state instead of y.
    uses_truth = False
    #: Keys of the own section reconfigure() takes in flight (with _live_settings).
    live_keys: tuple = ()

    def __init__(self, config: dict, dt: float):
        self.config = config
        self.dt = float(dt)
        #: Graph step index of the first step (set by the host before reset(); 0 for a
        #: flight-long observer). Lets a filter know the phase of the sensor's noise hold.
        self.start_step = 0
        self._events: list[tuple[str, str]] = []

    def report(self, kind: str, detail: str) -> None:
        """Queue an event (e.g. 'nan' after a reset to good weights) for the host to publish."""
        self._events.append((kind, detail))

    def drain_events(self) -> list[tuple[str, str]]:
        events, self._events = self._events, []
        return events

    def reset(self, y0, u0) -> None:
        self._reset(check_vector('y0', y0, 6), check_vector('u0', u0, 4))

    def step(self, y, u_prev, dt) -> np.ndarray:
        estimate = self._step(check_vector('y', y, 6), check_vector('u_prev', u_prev, 4), float(dt))
        return np.asarray(estimate, dtype=float)

    def diagnostics(self) -> dict:
        return {}

    def reconfigure(self, changes: dict) -> None:
        """New values of `live_keys` between two steps (module docstring); ValueError
        (LiveChangeRefused) and nothing changes."""
        name = self.config.get('name', type(self).__name__)
        apply_live_settings(self, self.live_keys, self._live_settings, changes, name)

    def _live_settings(self, config: dict) -> dict:
        """The attributes the live keys set, from a whole configuration (validated)."""
        raise LiveChangeRefused(f'{type(self).__qualname__} takes no live changes')

    def _reset(self, y0: np.ndarray, u0: np.ndarray) -> None:  # pragma: no cover - interface
        raise NotImplementedError

    def _step(self, y: np.ndarray, u_prev: np.ndarray, dt: float) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError


def drained_events(observer) -> list[tuple[str, str]]:
    """Events an observer queued with report(); a class without the hook has none."""
    drain = getattr(observer, 'drain_events', None)
    return list(drain()) if callable(drain) else []
