"""`quad bench`'s graph section (quad_bringup.evaluate.bench): the lockstep node graph, the
SMO graph (plant, controller, smo, recorder) and the default four-observer graph, each in
the three process layouts of the ring section (bench_ring.LAYOUTS: processes, composed,
mixed; issue 22), beside the ring flown in the same layout: real-time factor, wall ms per
step against the ring's, CPU ms per step of each process; then nodes added to the graph in
the default layout. Goals: the composed graph within 1.5 x of its own ring per step
(issue 22), the default layout's graphs at >= 10 x and >= 5 x real time. Nothing asserted.
"""
from __future__ import annotations

import copy
import tempfile
from pathlib import Path

from .bench_ring import LAYOUTS, layout_of

#: issue 22: the composed graph's wall time per step at most this many times its ring's
GOAL_OVER_RING = 1.5


def graph_run(cfg: dict):
    """One lockstep flight of `cfg` through the launcher (not scored): its RunResult."""
    from ..launch.launcher import launch
    with tempfile.TemporaryDirectory(prefix='quad-bench-') as tmp:
        result = launch(cfg, Path(tmp) / 'run', show_progress=False, score=False)
    if result.outcome != 'completed':
        raise RuntimeError(f'bench flight {result.outcome}: {result.reason}')
    return result


def with_extra_observers(cfg: dict, n: int) -> dict:
    """n more SMO instances as user-class observers (smo_2, smo_3, ...)."""
    cfg = copy.deepcopy(cfg)
    for i in range(2, 2 + n):
        name = f'smo_{i}'
        cfg['run']['observers'].append(name)
        cfg['run']['observer_classes'][name] = 'quad_observers.smo:SlidingModeObserver'
        cfg[name] = copy.deepcopy(cfg['smo'])
    return cfg


def in_layout(cfg: dict, layout: str) -> dict:
    cfg = copy.deepcopy(cfg)
    cfg['run']['layout'] = layout
    return cfg


def graph_section(rows: list, goals: list, summary: dict, graphs, *, ring_rtf: dict,
                  duration: float, rate: float, inprocess_rtf: float | None = None,
                  ping_pong: float | None = None) -> None:
    """Fly each (label, cfg) of `graphs` in every layout of LAYOUTS; append rows and goals;
    summary['graph_rtf'] / ['graph_default_rtf'] (the configured layout's, as before),
    ['graph_layouts'] ({label: {layout: rtf}}) and ['graph_over_ring'] ({label: {layout:
    wall per step over the ring's in that layout}})."""
    n_steps = duration * rate
    by_layout, over_ring, configured = {}, {}, {}
    for label, cfg in graphs:
        observers = cfg['run']['observers']
        by_layout[label], over_ring[label] = {}, {}
        base = None
        for name in LAYOUTS:
            run = graph_run(in_layout(cfg, layout_of(name, observers)))
            rtf = run.real_time_factor
            by_layout[label][name] = rtf
            base = base or rtf
            ring_key = label if name == 'processes' else f'{label} {name}'
            parts = [] if name == 'processes' else [f'{rtf / base:.2f} x the processes graph']
            if ring_key in ring_rtf:
                over_ring[label][name] = slow = ring_rtf[ring_key] / rtf
                parts.insert(0, f'{slow:.2f} x the {name} ring per step')
            if inprocess_rtf and label == 'smo':
                parts.append(f'{rtf / inprocess_rtf:.3f} of in-process')
            if ping_pong and label == 'smo':
                parts.append(f'{rtf * rate / ping_pong:.3f} steps per ping-pong round trip')
            what = f'graph lockstep, {label} graph ({", ".join(observers)}), {name}'
            rows.append((f'{what}: real-time factor', rtf, '; '.join(parts) or None))
            wall_ms = run.wall_s / n_steps * 1e3
            rows.append((f'  {what}: wall ms per step', wall_ms,
                         f'{sum(run.cpu_s.values()) / n_steps * 1e3 / wall_ms:.2f} cores '
                         'busy on average'))
            for pname, cpu in sorted(run.cpu_s.items(), key=lambda kv: -kv[1]):
                rows.append((f'  {what}: CPU ms per step: {pname}', cpu / n_steps * 1e3,
                             f'{cpu / run.wall_s:.0%} of one core'))
            if name == cfg['run']['layout']:
                configured[label] = rtf
        if 'composed' in over_ring[label]:
            slow = over_ring[label]['composed']
            goals.append((f'composed graph within {GOAL_OVER_RING} x its ring per step, {label}',
                          f'{slow:.2f} x the ring per step', f'<= {GOAL_OVER_RING} x',
                          slow <= GOAL_OVER_RING))
    smo_cfg = dict(graphs)['smo']
    smo, dflt = configured.get('smo'), configured.get('default')
    layout = smo_cfg['run']['layout']
    if smo is not None:
        goals.append((f'graph lockstep, smo graph ({layout})', f'{smo:.2f} x real time',
                      '>= 10 x', smo >= 10))
        for n in (1, 2):
            rtf = graph_run(with_extra_observers(smo_cfg, n)).real_time_factor
            per_obs_ms = (1 / (rtf * rate) - 1 / (smo * rate)) * 1e3 / n
            rows.append((f'graph real-time factor with {n} added observer node(s) ({layout})',
                         rtf, f'{rtf / smo:.3f} of the smo graph; {per_obs_ms:.3f} ms per '
                         'step per added observer'))
    if dflt is not None:
        goals.append((f'graph lockstep, default graph ({layout})', f'{dflt:.2f} x real time',
                      '>= 5 x', dflt >= 5))
    summary['graph_rtf'] = smo
    summary['graph_default_rtf'] = dflt
    summary['graph_layouts'] = by_layout
    summary['graph_over_ring'] = over_ring
