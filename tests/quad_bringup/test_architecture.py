"""The layering the README's package map promises, read from the source (static imports,
top-level and inside functions): no import circles in quad_bringup, the in-process engine
independent of the launcher, the cores independent of quad_bringup, and the ROS-free
modules free of ROS."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGE_DIRS = {'quad_msgs_py': ROOT / 'quad_msgs_py' / 'quad_msgs_py',
                'quad_plant': ROOT / 'quad_plant' / 'quad_plant',
                'quad_observers': ROOT / 'quad_observers' / 'quad_observers',
                'quad_smc': ROOT / 'quad_smc' / 'quad_smc',
                'quad_bringup': ROOT / 'bringup' / 'quad_bringup'}
ROS_MODULES = ('rclpy', 'std_msgs', 'nav_msgs', 'geometry_msgs', 'sensor_msgs',
               'diagnostic_msgs', 'rosgraph_msgs', 'rcl_interfaces', 'builtin_interfaces')


def modules() -> dict[str, Path]:
    out = {}
    for package, folder in PACKAGE_DIRS.items():
        for path in folder.rglob('*.py'):
            parts = (package, *path.relative_to(folder).with_suffix('').parts)
            if parts[-1] == '__init__':
                parts = parts[:-1]
            out['.'.join(parts)] = path
    return out


MODULES = modules()


def imports_of(name: str) -> set[str]:
    """Every module name `name` imports (absolute; `from X import y` gives X and X.y)."""
    path = MODULES[name]
    package = name if path.name == '__init__.py' else name.rsplit('.', 1)[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split('.')[:len(package.split('.')) - node.level + 1]
                target = '.'.join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ''
            out.add(target)
            out.update(f'{target}.{alias.name}' for alias in node.names)
    return out


def internal_edges() -> dict[str, set[str]]:
    return {name: {m for m in imports_of(name) if m in MODULES and m != name}
            for name in MODULES}


def test_the_module_list_is_read():
    assert 'quad_bringup.engine.inprocess' in MODULES
    assert 'quad_plant.barrier' in MODULES
    assert 'quad_bringup.launch.launcher' in imports_of('quad_bringup.api')
    assert 'quad_bringup.api' in imports_of('quad_bringup.cli.fly')   # built on the API


def test_no_import_circles_in_quad_bringup():
    edges = internal_edges()
    # Tarjan's strongly connected components
    index, low, stack, on_stack, circles = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                circles.append(sorted(component))

    for name in MODULES:
        if name not in index:
            visit(name)
    assert circles == []


def reachable(start: str) -> set[str]:
    edges = internal_edges()
    seen, todo = set(), [start]
    while todo:
        for w in edges[todo.pop()]:
            if w not in seen:
                seen.add(w)
                todo.append(w)
    return seen


def test_the_in_process_engine_does_not_need_the_launcher():
    assert not any(m.startswith('quad_bringup.launch') for m in
                   reachable('quad_bringup.engine.inprocess'))


@pytest.mark.parametrize('package', ['quad_msgs_py', 'quad_plant', 'quad_observers', 'quad_smc'])
def test_cores_do_not_import_quad_bringup(package):
    users = [name for name in MODULES if name.startswith(package + '.') or name == package
             if any(m.split('.')[0] == 'quad_bringup' for m in imports_of(name))]
    assert users == []


@pytest.mark.parametrize('module', ['quad_plant.barrier', 'quad_plant.pacer', 'quad_plant.plant',
                                    'quad_plant.angles',
                                    'quad_smc.selector', 'quad_smc.controller',
                                    'quad_observers.host', 'quad_observers.nn_observer',
                                    'quad_observers.smo', 'quad_observers.ekf',
                                    'quad_observers.search', 'quad_bringup.record.progress'])
def test_numerics_and_protocol_rules_are_ros_free(module):
    closure = {module} | reachable(module)
    ros = sorted(m for name in closure for m in imports_of(name)
                 if m.split('.')[0] in ROS_MODULES)
    assert ros == [], f'{module} reaches ROS through {ros}'
