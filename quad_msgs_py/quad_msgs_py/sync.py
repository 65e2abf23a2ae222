"""Messages of the internal coordination topics under /quad/sync/ (std_msgs/String, JSON).

/quad/sync/end, plant -> recorder, launcher: {"last_step": k, "outcome": OUTCOME, "reason":
..., "late_commands": n, "timeouts": n}; the flight is over after step k.

Observers joining and leaving a running graph (`quad observer start|stop`), two latched (reliable, transient-local) topics under /quad/sync/, std_msgs/String holding JSON:

- /quad/sync/membership, launcher -> plant, controller, recorder:
  {"action": "add" | "remove", "name": NAME, "request": ID}.
  `add` comes before the observer process exists: the three nodes subscribe to its estimate
  topic, so its handshake (every publisher matched) proves they hear it.
- /quad/sync/joined, plant -> everyone:
  {"action": "joined", "name": NAME, "step": k0, "request": ID}: the observer announced
  itself ready; it owes estimates from step k0 (the plant's next step) on, and the lockstep
  barrier waits for it from k0;
  {"action": "left", "name": NAME, "step": k, "request": ID}: the barrier no longer waits for
  it after step k; the observer node exits.
"""
from __future__ import annotations

import json

from std_msgs.msg import String

from .convert import MessageError
from .topics import validate_observer_name

ADD, REMOVE = 'add', 'remove'
JOINED, LEFT = 'joined', 'left'
OUTCOMES = ('completed', 'diverged', 'aborted')


def encode_end(last_step: int, outcome: str, reason: str, **counts: int) -> String:
    body = {'last_step': int(last_step), 'outcome': outcome, 'reason': reason}
    body.update({key: int(v) for key, v in counts.items()})
    return String(data=json.dumps(body))


def parse_end(text: str) -> dict:
    """The end report, checked (an int last_step >= -1, a known outcome); MessageError else."""
    try:
        body = json.loads(text)
    except (TypeError, ValueError, RecursionError) as exc:
        raise MessageError(f'end report is not JSON: {exc}') from None
    step = body.get('last_step') if isinstance(body, dict) else None
    if isinstance(step, bool) or not isinstance(step, int) or step < -1 \
            or body.get('outcome') not in OUTCOMES:
        raise MessageError(f'end report needs an int last_step >= -1 and an outcome in '
                           f'{list(OUTCOMES)}, got {str(text)[:200]!r}')
    return body


def encode(action: str, name: str, request: str = '', step: int | None = None) -> String:
    body = {'action': action, 'name': name, 'request': request}
    if step is not None:
        body['step'] = int(step)
    return String(data=json.dumps(body, sort_keys=True))


def decode(msg, actions: tuple[str, ...]) -> dict:
    """The message's dict, checked: an allowed action, a valid observer name, an int step
    when the action carries one. MessageError otherwise (a node reports it and goes on)."""
    try:
        body = json.loads(msg.data)
    except (TypeError, ValueError, RecursionError) as exc:
        raise MessageError(f'not JSON: {exc}') from None
    if not isinstance(body, dict) or body.get('action') not in actions:
        raise MessageError(f'expected an object with action in {list(actions)}, got {msg.data[:200]!r}')
    try:
        validate_observer_name(body.get('name'))
    except ValueError as exc:
        raise MessageError(str(exc)) from None
    if body['action'] in (JOINED, LEFT):
        step = body.get('step')
        lowest = 0 if body['action'] == JOINED else -1     # left before step 0: -1
        if isinstance(step, bool) or not isinstance(step, int) or step < lowest:
            raise MessageError(f'{body["action"]} needs an int step >= {lowest}, got {step!r}')
    body['request'] = str(body.get('request', ''))
    return body
