"""Per-run DDS isolation: a ROS_DOMAIN_ID no other live run on this host holds, and the
environment every process of a run gets (loopback-only discovery by default).

Leases are advisory file locks (fcntl) under the temp dir: held while the run lives,
released by the kernel even if the holder is SIGKILLed, so ids never leak.
"""
from __future__ import annotations

import fcntl
import os
import sys
import tempfile
from pathlib import Path

DOMAIN_RANGE = range(1, 102)          # 0-101 are safe for every RMW; 0 is left to users
LOCK_DIR = Path(tempfile.gettempdir()) / 'quadsitl-domains'


class DomainLease:
    def __init__(self, domain_id: int, handle):
        self.domain_id = domain_id
        self._handle = handle

    @classmethod
    def acquire(cls, preferred: int | None = None) -> 'DomainLease':
        LOCK_DIR.mkdir(parents=True, exist_ok=True)
        candidates = list(DOMAIN_RANGE)
        start = (os.getpid() % len(candidates)) if preferred is None else candidates.index(preferred)
        for domain in candidates[start:] + candidates[:start]:
            handle = open(LOCK_DIR / f'{domain}.lock', 'a+')
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                handle.close()
                continue
            handle.seek(0)
            handle.truncate()
            handle.write(f'{os.getpid()}\n')
            handle.flush()
            return cls(domain, handle)
        raise RuntimeError(f'no free ROS_DOMAIN_ID in {DOMAIN_RANGE.start}..'
                           f'{DOMAIN_RANGE.stop - 1}: too many quadsitl runs on this host')

    def release(self):
        if self._handle is not None:
            fcntl.flock(self._handle, fcntl.LOCK_UN)
            self._handle.close()
            self._handle = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()


def run_environment(domain_id: int, run_id: str, base=None) -> dict:
    """The environment of every process of a run."""
    env = dict(os.environ if base is None else base)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    # Loopback only unless the user opted in (QUAD_DISCOVERY_RANGE=SUBNET, ...).
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = os.environ.get('QUAD_DISCOVERY_RANGE', 'LOCALHOST')
    env['QUAD_RUN_ID'] = run_id
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    prefix = sys.prefix
    paths = [p for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    if prefix not in paths:
        env['AMENT_PREFIX_PATH'] = os.pathsep.join([prefix] + paths)
    env['PYTHONUNBUFFERED'] = '1'
    return env


def apply_to_this_process(domain_id: int, run_id: str):
    """Set the run's DDS environment in this process too (before rclpy.init)."""
    os.environ.update({k: v for k, v in run_environment(domain_id, run_id).items()
                       if k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE',
                                'AMENT_PREFIX_PATH', 'RMW_IMPLEMENTATION')})
