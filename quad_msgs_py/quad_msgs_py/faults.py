"""Fault injection as configuration (docs/protocol.md "Injected faults"); no rclpy here.

A fault makes one node misbehave from a step on, in any process layout, without a signal:
- `silent`: the node stops publishing (every topic, /diagnostics too, after the fault's own
  event); it still takes its inputs;
- `nan`: its step outputs become non-finite (the plant's measurement, the controller's rotor
  command and control, an observer's estimate; the recorder has none);
- `stall`: the callback that reaches the fault's step blocks for `for_s` seconds of wall time
  (default 1 s), once; in a container this delays every node of the process;
- `freeze`: silent and deaf (its subscriptions and timers do nothing), as a stopped process;
- `clear` (at runtime only, `quad fault NODE clear`): ends a silent, nan or freeze fault.

Scheduled faults are `run.faults`, a list of {node, at_s, kind[, for_s]}: each begins at
the first step the node handles at or after `at_s` seconds of sim time. At runtime
`quad fault NODE KIND [--for S]` sets the node's `fault` parameter (`KIND` or `KIND:FOR_S`);
it begins at the node's next step. Either way the node reports a `fault` event stamped with
the step it began, so it is in the bag and in score.json.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .graph import RECORDER

SILENT, NAN, STALL, FREEZE, CLEAR = 'silent', 'nan', 'stall', 'freeze', 'clear'
KINDS = (SILENT, NAN, STALL, FREEZE)
#: The node parameter `quad fault` sets.
PARAMETER = 'fault'
DEFAULT_STALL_S = 1.0
#: Nodes whose step outputs carry no values a `nan` fault could spoil.
NO_VALUES = (RECORDER,)


class FaultError(ValueError):
    """A fault that cannot be injected (the message says why)."""


@dataclass(frozen=True)
class Fault:
    node: str
    kind: str
    at_s: float = 0.0
    for_s: float = DEFAULT_STALL_S       # stall only: how long the callback blocks

    def describe(self) -> str:
        return f'{self.kind} for {self.for_s:g} s' if self.kind == STALL else self.kind


def _number(value, what: str, lowest: float = 0.0) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value) or value < lowest:
        raise FaultError(f'{what} must be a finite number >= {lowest:g}, got {value!r}')
    return float(value)


def check_kind(node: str, kind: str, runtime: bool = False) -> None:
    kinds = KINDS + ((CLEAR,) if runtime else ())
    if kind not in kinds:
        raise FaultError(f'unknown fault kind {kind!r} for {node}: one of {", ".join(kinds)}')
    if kind == NAN and node in NO_VALUES:
        raise FaultError(f'a nan fault needs values to spoil; the {node} publishes none '
                         '(silent, stall or freeze apply)')


def parse_schedule(value, nodes=None) -> list[Fault]:
    """run.faults checked against the run's nodes (None: any name): a list of {node, at_s,
    kind[, for_s]}."""
    if value in (None, []):
        return []
    if not isinstance(value, list):
        raise FaultError(f'run.faults must be a list of {{node, at_s, kind}}, got {value!r}')
    faults = []
    for i, entry in enumerate(value):
        where = f'run.faults[{i}]'
        if not isinstance(entry, dict):
            raise FaultError(f'{where} must be a mapping {{node, at_s, kind[, for_s]}}, '
                             f'got {entry!r}')
        unknown = sorted(set(entry) - {'node', 'at_s', 'kind', 'for_s'})
        if unknown:
            raise FaultError(f'{where}: unknown keys {unknown} (node, at_s, kind, for_s)')
        node = entry.get('node')
        if not isinstance(node, str) or (nodes is not None and node not in nodes):
            raise FaultError(f'{where}: node {node!r} is no node of this run '
                             f'({", ".join(nodes or ())})')
        kind = entry.get('kind')
        try:
            check_kind(node, kind)
        except FaultError as exc:
            raise FaultError(f'{where}: {exc}') from None
        at_s = _number(entry.get('at_s'), f'{where}.at_s')
        for_s = _number(entry.get('for_s', DEFAULT_STALL_S), f'{where}.for_s')
        if 'for_s' in entry and kind != STALL:
            raise FaultError(f'{where}: for_s is the stall\'s blocking time; a {kind} fault '
                             'lasts to the end of the flight (or `quad fault NODE clear`)')
        faults.append(Fault(node, kind, at_s, for_s))
    return faults


def parse_request(node: str, text: str) -> Fault:
    """A runtime request, the `fault` parameter's value: KIND or KIND:FOR_S."""
    kind, _, duration = str(text).strip().partition(':')
    check_kind(node, kind, runtime=True)
    for_s = DEFAULT_STALL_S
    if duration:
        if kind != STALL:
            raise FaultError(f'{text!r}: only a stall takes a duration (stall:SECONDS)')
        try:
            seconds = float(duration)
        except ValueError:
            raise FaultError(f'{text!r}: the duration must be a number of seconds') from None
        for_s = _number(seconds, 'the stall\'s duration')
    return Fault(node, kind, 0.0, for_s)


class FaultState:
    """One node's faults: the schedule's, in step order, and the one asked for at runtime.

    The node calls `due(k)` at each step it handles; it returns the faults beginning at k,
    and the node reports each (while it can still publish) and then applies it: `apply`
    for silent/nan/freeze/clear (flags), a stall as one blocking wait."""

    def __init__(self, schedule: list[Fault], rate_hz: float):
        self.pending = sorted(((int(math.ceil(f.at_s * rate_hz - 1e-9)), f) for f in schedule),
                              key=lambda item: item[0])
        self.requested: list[Fault] = []
        self.silent = self.nan = self.frozen = False
        # the earliest step anything is due (None: nothing pending)
        self.next_step = self.pending[0][0] if self.pending else None

    def request(self, fault: Fault) -> None:
        self.requested.append(fault)
        self.next_step = -1             # at the next step the node handles

    def due(self, k: int) -> list[Fault]:
        if self.next_step is None or k < self.next_step:
            return []
        out = []
        while self.pending and self.pending[0][0] <= k:
            out.append(self.pending.pop(0)[1])
        out += self.requested
        self.requested = []
        self.next_step = self.pending[0][0] if self.pending else None
        return out

    def apply(self, fault: Fault) -> None:
        if fault.kind == CLEAR:
            self.silent = self.nan = self.frozen = False
        elif fault.kind == SILENT:
            self.silent = True
        elif fault.kind == NAN:
            self.nan = True
        elif fault.kind == FREEZE:
            self.silent = self.frozen = True
