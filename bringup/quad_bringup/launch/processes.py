"""The graph's node processes: started in their own process group with a parent-death
signal (no node outlives a SIGKILLed launcher), measured (CPU seconds), stopped (SIGINT ->
SIGTERM -> SIGKILL per group, each followed by SIGCONT so a stopped process dies too).
Used by the launcher and by live membership (observers started and stopped in flight).
"""
from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

PR_SET_PDEATHSIG = 1
STOP_GRACE_S = (5.0, 3.0)   # SIGINT, then SIGTERM, then SIGKILL


def _die_with_parent():
    """preexec_fn: SIGTERM this child when the launcher dies (Linux prctl)."""
    try:
        ctypes.CDLL('libc.so.6', use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass


@dataclass
class NodeProcess:
    """One process of the graph: a node's, or a container's (`nodes`: the nodes it hosts)."""
    name: str
    argv: list
    popen: subprocess.Popen
    log_path: Path
    nodes: tuple = ()

    def __post_init__(self):
        self.nodes = tuple(self.nodes) or (self.name,)

    @property
    def pid(self) -> int:
        return self.popen.pid

    def alive(self) -> bool:
        return self.popen.poll() is None


def spawn(name: str, argv: list, env: dict, log_dir: Path, nodes=()) -> NodeProcess:
    log_path = log_dir / f'{name}.log'
    log = open(log_path, 'wb')
    popen = subprocess.Popen(argv, env=env, stdout=log, stderr=subprocess.STDOUT,
                             stdin=subprocess.DEVNULL, start_new_session=True,
                             preexec_fn=_die_with_parent)
    log.close()
    return NodeProcess(name, argv, popen, log_path, tuple(nodes))


def cpu_seconds(pid: int) -> float | None:
    """User + system CPU time of a live process (Linux /proc), None if it is gone."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except (OSError, IndexError):
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def stop(processes: list[NodeProcess]):
    """SIGINT -> SIGTERM -> SIGKILL to each process group, all at once per stage."""
    for sig, grace in ((signal.SIGINT, STOP_GRACE_S[0]), (signal.SIGTERM, STOP_GRACE_S[1]),
                       (signal.SIGKILL, 2.0)):
        alive = [p for p in processes if p.alive()]
        if not alive:
            break
        for p in alive:
            try:
                os.killpg(p.pid, sig)
                os.killpg(p.pid, signal.SIGCONT)      # a stopped process must see it
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + grace
        while time.monotonic() < deadline and any(p.alive() for p in alive):
            time.sleep(0.02)
    for p in processes:
        try:                                   # anything left in the group (grandchildren)
            os.killpg(p.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        p.popen.wait()
