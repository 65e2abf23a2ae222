"""`quad bench`'s ring section (quad_bringup.evaluate.bench): the bare lockstep ring
(quad_bringup.evaluate.ring; issue 12) for the SMO graph and the default four-observer
graph, each in three process layouts (issue 22): `processes` (one process per node, the
graph today), `composed` (every node in one process on one EventsExecutor) and `mixed`
(plant, controller and recorder in one process, the observers in a second). Rows: steps
per second, real-time factor, total CPU ms per step and CPU ms per step of each process
(nodes sharing a process share its CPU); the count table of each graph (stderr; every
layout's measured counts against the plan); the goals: the composed ring >= 1.8 x the
processes ring in steps per second and <= 1/3 of its total CPU per step. Nothing asserted.
"""
from __future__ import annotations

import sys

from . import ring

#: The bench's layouts, in the order run and shown.
LAYOUTS = ('processes', 'composed', 'mixed')
#: The issue 22 goals: composed over processes.
GOAL_STEPS_RATIO = 1.8
GOAL_CPU_RATIO = 1 / 3


def layout_of(name: str, observers) -> str:
    """The ring layout string of a bench layout name."""
    return ring.mixed_layout(observers) if name == 'mixed' else name


def ring_section(rows: list, goals: list, summary: dict, configs, *, n_steps: int,
                 rate: float, window: int, ping_pong: float | None = None) -> dict:
    """Fly the ring for each (label, observers, feedback) of `configs` in every layout of
    LAYOUTS; append the rows and goals; summary['ring_rtf'] ({label: the processes ring's
    real-time factor, 'label layout': the others'}) and summary['counts_per_step'] (the
    plan). Returns summary['ring_rtf'] (the graph section compares against its labels)."""
    ring_rtf, counts = {}, {}
    for label, observers, feedback in configs:
        table = ring.count_table(observers, feedback)
        counts[label] = table
        tot = table['total']
        results = {}
        for name in LAYOUTS:
            layout = layout_of(name, observers)
            result = results[name] = ring.run_ring(
                observers, feedback, n_steps=n_steps, warmup=min(200, n_steps // 5),
                window=window, rate_hz=rate, layout=layout)
            ring_rtf[label if name == 'processes' else f'{label} {name}'] = \
                result.real_time_factor
            _print_counts(label, name, observers, feedback, result)
        base = results['processes']
        for name, result in results.items():
            what = f'ring floor, {label} graph ({", ".join(observers)}), {name}'
            versus = '' if name == 'processes' else '; {:.2f} x the processes ring'
            steps_note = (f'{result.timed_steps} steps; {tot["publishes"]:.1f} publishes, '
                          f'{tot["takes"]:.1f} takes per step; {len(result.processes)} '
                          f'process(es)' + (f'; {result.steps_per_s / ping_pong:.2f} steps '
                                            'per ping-pong round trip' if ping_pong else '')
                          + versus.format(result.steps_per_s / base.steps_per_s))
            rows.append((f'{what}: steps/s', result.steps_per_s, steps_note))
            rows.append((f'{what}: real-time factor', result.real_time_factor,
                         f'at {rate:.0f} Hz'))
            cpu = result.cpu_ms_per_step_total()
            wall_ms = 1e3 / result.steps_per_s
            rows.append((f'{what}: CPU ms per step, total', cpu,
                         f'{cpu / wall_ms:.2f} cores busy on average'
                         + versus.format(cpu / base.cpu_ms_per_step_total())))
            for pname, ms in result.cpu_ms_per_step_by_process().items():
                nodes = result.processes[pname]
                rows.append((f'  {what}: CPU ms per step: {pname}', ms,
                             (f'{", ".join(nodes)}; ' if nodes != [pname] else '')
                             + f'{ms / wall_ms:.0%} of one core'))
        composed = results['composed']
        steps_ratio = composed.steps_per_s / base.steps_per_s
        cpu_ratio = composed.cpu_ms_per_step_total() / base.cpu_ms_per_step_total()
        goals.append((f'ring composed over processes, steps/s, {label} (issue 22)',
                      f'{steps_ratio:.2f} x', f'>= {GOAL_STEPS_RATIO} x',
                      steps_ratio >= GOAL_STEPS_RATIO))
        goals.append((f'ring composed over processes, CPU per step, {label} (issue 22)',
                      f'{cpu_ratio:.2f} x', '<= 1/3 x', cpu_ratio <= GOAL_CPU_RATIO))
    summary['ring_rtf'] = ring_rtf
    summary['counts_per_step'] = counts
    return ring_rtf


def _print_counts(label: str, name: str, observers, feedback: str, result):
    """The count table of the processes ring (stderr); for another layout one line if its
    measured counts equal the plan's, else its table."""
    plan = ring.count_table(observers, feedback)
    measured = result.counts()
    same = all(abs(measured[n][k] - plan[n][k]) < 1e-9 for n in plan
               for k in ('publishes', 'takes'))
    if name != 'processes' and same:
        print(f'count table, {label} graph, {name} layout ({result.layout}): measured = plan',
              file=sys.stderr)
        return
    print(f'count table, {label} graph, {name} layout (per step; the recorder progress '
          f'every {ring.PROGRESS_EVERY_STEPS} steps = {1 / ring.PROGRESS_EVERY_STEPS:g})'
          + ('' if same else ': MEASURED DIFFERS FROM THE PLAN') + ':', file=sys.stderr)
    print(ring.format_counts(observers, feedback, result), file=sys.stderr)
