"""A flight's bag re-flown in process with the same live parameter changes.

`schedule_of(bag)`: the live changes the bag's `param` events record (docs/protocol.md "Live
parameter changes"), as the in-process engine's schedule [(k, node, changes)]. `rerun(bag)`:
the bag's stored configuration (its `quad_run` record: the configuration at the start of
the flight) flown by the in-process engine with that schedule. `compare_commands(bag,
record)`: how far the re-run's /quad/control is from the bag's, step by step.

The engine flies lockstep and reproduces what the schedule describes: a lockstep flight's
live changes, from the in-process engine or from the graph (there the re-run is the
engine's numbers, the same as the graph's). It does not reproduce what the bag's events do
not schedule (a `quad switch`, an observer started or stopped in flight) nor a realtime
flight's skipped steps: compare_commands then says from which step the commands part.
"""
from __future__ import annotations

import copy

import numpy as np

from quad_msgs_py import convert as C
from quad_msgs_py.graph import is_replay

from ..engine.inprocess import FlightRecord, fly
from .flightdata import FlightData, ScoreError, Series, resolve_bag_path
from .score import CONTROL_NAMES, live_changes


def _data(bag_or_flight_data) -> FlightData:
    if isinstance(bag_or_flight_data, FlightData):
        return bag_or_flight_data
    return FlightData(resolve_bag_path(bag_or_flight_data))


def _config(data: FlightData) -> dict:
    cfg = (data.run or {}).get('config')
    if not isinstance(cfg, dict):
        raise ScoreError(f'{data.bag_path}: no run configuration (quad_run metadata): cannot '
                         're-fly it')
    return cfg


def schedule_of(bag_or_flight_data) -> list[tuple[int, str, dict]]:
    """The live changes of a flight (a bag, a run folder or its FlightData) from its `param`
    events: [(k, node, changes)] sorted by step, k the first step computed with the new
    values (score.live_changes). A `param` event whose detail cannot be read is a
    ScoreError: the schedule would be incomplete."""
    changes, problems = live_changes(_data(bag_or_flight_data).events)
    if problems:
        raise ScoreError('; '.join(problems))
    return [(c['step'], c['node'], c['changes']) for c in changes]


def rerun(bag_path, bag_out=None) -> FlightRecord:
    """The bag's flight re-flown in process (quad_bringup.engine.inprocess.fly) from its
    stored configuration with its live changes (schedule_of); bag_out: write the re-run's
    bag there. ScoreError: no configuration, a replay's bag (the engine flies no replay);
    ScheduleError (a ValueError): a schedule the engine refuses."""
    data = _data(bag_path)
    cfg = copy.deepcopy(_config(data))
    if is_replay(cfg):
        raise ScoreError(f'{data.bag_path}: a replay (run.replay_source is set): the '
                         'in-process engine does not replay')
    return fly(cfg, bag_out, schedule=schedule_of(data))


def compare_commands(bag_path, record) -> dict:
    """/quad/control (U1..U4) of the bag against a re-run (a FlightRecord, or another bag /
    FlightData), over the steps both have: {'compared': steps, 'max_abs_diff' (0.0: bit for
    bit; inf where one is NaN and the other not; None if none compared), 'max_abs_diff_per_control'
    {U1..U4}, 'first_diff_step' (None: none differs), 'bag_steps', 'rerun_steps'}."""
    data = _data(bag_path)
    rate = float(_config(data)['run']['rate_hz'])
    ours = data.control
    if isinstance(record, FlightRecord):
        stamps = np.array([C.stamp_ns(k, rate) for k in range(len(record.control))],
                          dtype=np.int64)
        theirs = Series(stamps, np.asarray(record.control, dtype=float))
    else:
        theirs = _data(record).control
    stamps, ia, ib = np.intersect1d(ours.stamps, theirs.stamps, assume_unique=True,
                                    return_indices=True)
    a, b = ours.array[ia], theirs.array[ib]
    diff = np.where(a == b, 0.0, np.abs(a - b))
    nan_a, nan_b = np.isnan(a), np.isnan(b)
    diff[nan_a & nan_b] = 0.0
    diff[nan_a ^ nan_b] = np.inf
    differs = np.flatnonzero((diff > 0).any(axis=1)) if len(stamps) else np.zeros(0, int)
    first = (int(round(int(stamps[differs[0]]) * rate / 1e9)) if len(differs) else None)
    return {'compared': int(len(stamps)),
            'max_abs_diff': float(diff.max()) if len(stamps) else None,
            'max_abs_diff_per_control': ({name: float(diff[:, j].max())
                                          for j, name in enumerate(CONTROL_NAMES)}
                                         if len(stamps) else {}),
            'first_diff_step': first,
            'bag_steps': int(len(ours)), 'rerun_steps': int(len(theirs))}
