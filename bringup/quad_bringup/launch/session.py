"""A client of a live run: one rclpy session in the run's domain (loopback discovery).

What `quad switch`, `quad observer`, `quad set`, `quad bench --faults` and the tests use to
talk to a running graph: its sim clock, /quad/feedback as heard, parameter requests to its
nodes (the controller's `feedback`, the launcher's `observer_request`, any node's
configuration parameters, typed as declared), and a signal sent to a node at a given sim
time from inside the /clock callback.
"""
from __future__ import annotations

import json
import os
import time
from pathlib import Path

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from quad_msgs_py import topics as T
from quad_msgs_py.qos import LATEST_ONLY_QOS, qos_for

from ..errors import QuadError
from .domain import apply_to_this_process


class RemoteError(QuadError, RuntimeError):
    """A running graph could not be asked, or refused (the message says why)."""


def wait_live_graph(out_dir, proc=None, need_topics: bool = True,
                    timeout_s: float = 120.0) -> dict:
    """graph.json of the run in `out_dir` once the launcher wrote it (need_topics: once the
    flight is under way and the DDS graph was introspected). RemoteError if it does not come
    within timeout_s or the launcher process `proc` exits first (a hang watchdog)."""
    path = Path(out_dir) / 'graph.json'
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and (proc is None or proc.poll() is None):
        if path.exists():
            graph = json.loads(path.read_text())
            if graph.get('topics') or not need_topics:
                return graph
        time.sleep(0.05)
    raise RemoteError(f'no live graph in {out_dir} (launcher exit code '
                      f'{None if proc is None else proc.poll()})')


class GraphSession:
    def __init__(self, domain_id: int, run_id: str = 'client', node_name: str = 'quad_client'):
        apply_to_this_process(domain_id, run_id)
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(node_name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.sim_time = 0.0
        self.feedback: list[str] = []         # /quad/feedback as heard
        self._pending_signal = None           # (sim seconds, pid, signal, sent times)
        self._clients = {}
        self.node.create_subscription(Clock, T.CLOCK, self._on_clock, LATEST_ONLY_QOS)
        self.node.create_subscription(String, T.FEEDBACK, lambda m: self.feedback.append(m.data),
                                      qos_for(T.FEEDBACK))

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    def _on_clock(self, msg):
        self.sim_time = max(self.sim_time, msg.clock.sec + msg.clock.nanosec * 1e-9)
        pending = self._pending_signal
        if pending is not None and not pending[3] and self.sim_time >= pending[0]:
            try:
                os.kill(pending[1], pending[2])
            except ProcessLookupError:
                self._pending_signal = None     # it ended already: nothing was sent
                return
            pending[3].append(self.sim_time)

    def spin_until(self, done, timeout_s: float) -> bool:
        """Spin until done() is true or timeout_s (wall) has passed; returns done()."""
        deadline = time.monotonic() + timeout_s
        while not done() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)
        return bool(done())

    def wait_sim_time(self, seconds: float, timeout_s: float = 180.0) -> float:
        self.spin_until(lambda: self.sim_time >= seconds, timeout_s)
        return self.sim_time

    def wait_feedback(self, name: str, timeout_s: float = 60.0) -> bool:
        """Until /quad/feedback names `name` (a switch took effect)."""
        return self.spin_until(lambda: bool(self.feedback) and self.feedback[-1] == name,
                               timeout_s)

    def signal_at(self, seconds: float, pid: int, sig, timeout_s: float = 180.0,
                  stop=lambda: False) -> float | None:
        """Send `sig` to `pid` from the /clock callback once sim time reaches `seconds` (this
        process's view of the clock); the sim time it was sent at, None if never reached:
        timeout_s (wall) passed, stop() became true (e.g. the flight ended first) or `pid`
        had ended."""
        sent: list[float] = []
        self._pending_signal = pending = (seconds, pid, sig, sent)
        self.spin_until(lambda: bool(sent) or self._pending_signal is not pending or stop(),
                        timeout_s)
        self._pending_signal = None
        return sent[0] if sent else None

    def parameter_client(self, node_name: str, timeout_s: float = 10.0):
        """The SetParameters client of /<node_name>, created and discovered once. A client
        that asks right after discovering the service can lose the first answer (the
        server's reply writer may not have matched it yet); a caller that will ask later
        calls this early, so discovery has settled by then. RemoteError if no service."""
        from rcl_interfaces.srv import SetParameters
        return self._service(node_name, 'set_parameters', SetParameters, timeout_s)

    def set_parameter(self, node_name: str, name: str, value, timeout_s: float = 10.0,
                      kind: str = 'string'):
        """SetParameters(name=value) on /<node_name>, value of the parameter type `kind`
        (quad_msgs_py.parameters.parameter_kind's names; a string by default); its
        SetParametersResult. RemoteError when the node has no parameter service or does not
        answer."""
        from rcl_interfaces.msg import Parameter
        from rcl_interfaces.srv import SetParameters
        client = self.parameter_client(node_name, timeout_s)
        future = client.call_async(SetParameters.Request(parameters=[Parameter(
            name=name, value=parameter_value(value, kind))]))
        return self._answer(future, node_name, timeout_s).results[0]

    def describe_parameter(self, node_name: str, name: str, timeout_s: float = 10.0):
        """The ParameterDescriptor of /<node_name>'s `name` (type PARAMETER_NOT_SET: no such
        parameter). RemoteError when the node does not answer."""
        from rcl_interfaces.srv import DescribeParameters
        client = self._service(node_name, 'describe_parameters', DescribeParameters, timeout_s)
        future = client.call_async(DescribeParameters.Request(names=[name]))
        descriptors = self._answer(future, node_name, timeout_s).descriptors
        if not descriptors:
            from rcl_interfaces.msg import ParameterDescriptor
            return ParameterDescriptor(name=name)
        return descriptors[0]

    def list_parameters(self, node_name: str, timeout_s: float = 10.0) -> list[str]:
        from rcl_interfaces.srv import ListParameters
        client = self._service(node_name, 'list_parameters', ListParameters, timeout_s)
        future = client.call_async(ListParameters.Request())
        return list(self._answer(future, node_name, timeout_s).result.names)

    def _service(self, node_name: str, service: str, srv_type, timeout_s: float):
        key = (node_name, service)
        client = self._clients.get(key)
        if client is None:
            client = self.node.create_client(srv_type, f'/{node_name}/{service}')
            if not client.wait_for_service(timeout_sec=timeout_s):
                raise RemoteError(f'the {node_name} does not answer (no {service} service)'
                                  if service != 'set_parameters' else
                                  f'the {node_name} does not answer (no parameter service)')
            self._clients[key] = client
        return client

    def _answer(self, future, node_name: str, timeout_s: float):
        if not self.spin_until(future.done, timeout_s):
            raise RemoteError(f'no answer from the {node_name} within {timeout_s:g} s')
        return future.result()


#: rcl_interfaces ParameterType names of quad_msgs_py.parameters.parameter_kind's kinds.
KIND_FIELDS = {'bool': 'bool_value', 'integer': 'integer_value', 'double': 'double_value',
               'string': 'string_value', 'bool_array': 'bool_array_value',
               'integer_array': 'integer_array_value', 'double_array': 'double_array_value',
               'string_array': 'string_array_value'}


def parameter_kind_of_type(type_id: int) -> str | None:
    """quad_msgs_py.parameters' kind name of a ParameterType constant (None: not set)."""
    from rcl_interfaces.msg import ParameterType
    for kind in KIND_FIELDS:
        if getattr(ParameterType, f'PARAMETER_{kind.upper()}') == type_id:
            return kind
    return None


def parameter_value(value, kind: str):
    """A ParameterValue of type `kind` holding value."""
    from rcl_interfaces.msg import ParameterType, ParameterValue
    out = ParameterValue(type=getattr(ParameterType, f'PARAMETER_{kind.upper()}'))
    setattr(out, KIND_FIELDS[kind], value)
    return out
