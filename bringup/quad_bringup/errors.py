"""The one exception type of quadsitl's errors that a user can act on (docs/api.md "Errors").

Every error the `quad` command reports as a message rather than a traceback is a
`QuadError`: a malformed or invalid configuration (`quad_bringup.config.ConfigError`), a bag
that cannot be scored (`quad_bringup.evaluate.flightdata.ScoreError`), a schedule of live
changes the graph would refuse (`quad_bringup.engine.inprocess.ScheduleError`), a running
graph that cannot be asked (`quad_bringup.launch.session.RemoteError`), a run folder that
is already used (`RunFolderExists`). A script catches them all with ``except QuadError``;
``str(exc)`` is the message the command prints. Each subclass also keeps the built-in base
it had before (ValueError, RuntimeError, FileExistsError), so older callers still catch it.
"""
from __future__ import annotations


class QuadError(Exception):
    """An error of quadsitl with a message that says what is wrong and what to do."""


class RunFolderExists(QuadError, FileExistsError):
    """A flight was asked to write into a run folder that already holds one."""
