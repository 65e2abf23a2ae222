"""The recorder's live view: the recorded messages, as they are written to the bag, on a
Foxglove SDK WebSocket server (`quad fly --foxglove [PORT]`, docs/live-view.md).

Each topic is a channel with message encoding ``cdr`` and the ``ros2msg`` schema the bag
stores for its type (quad_bringup.record.bag.definitions, the bag writer's source), so the
Foxglove app decodes the very bytes the bag holds; each message is logged with the sim-time
stamp it is written to the bag with as its log time.

A viewer never changes or blocks the flight: the SDK sends from threads of its own, with a
bounded queue per client that drops the oldest messages of a client that does not keep up
(log() returns at once); nothing a client does raises into the caller, and a message the
SDK refuses is counted (the first one logged), never raised. The server listens on
127.0.0.1 unless another host is asked for.
"""
from __future__ import annotations

import logging
from collections.abc import Callable

from .bag.definitions import full_type_name, message_definition

DEFAULT_HOST = '127.0.0.1'
DEFAULT_PORT = 8765
SERVER_NAME = 'quadsitl'

_log = logging.getLogger(__name__)


def parse_address(text: str) -> tuple[str, int]:
    """'HOST:PORT' (an IPv6 host in brackets: '[::1]:8765') -> (host, port); ValueError if
    it is not one (port 0: any free port)."""
    host, sep, port = str(text).strip().rpartition(':')
    host = host[1:-1] if host.startswith('[') and host.endswith(']') else host
    if not sep or not host:
        raise ValueError(f'{text!r} is not HOST:PORT')
    try:
        number = int(port)
    except ValueError:
        raise ValueError(f'{text!r}: port {port!r} is not a number') from None
    if not 0 <= number <= 65535:
        raise ValueError(f'{text!r}: port {number} outside 0..65535')
    return host, number


def listen_address(host: str, port: int) -> str:
    """'HOST:PORT' of a live view on host:port (an IPv6 host in brackets), after checking
    that the port can be listened on now: OSError if not (taken, or the host is no
    interface of this machine). A live view asked for and silently missing would be worse
    than no flight. (Taken between this check and the recorder's start, the recorder flies
    without it and says so in its log.)"""
    import socket
    family, _, _, _, address = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)[0]
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        probe.bind(address)
    return f'[{host}]:{port}' if ':' in host else f'{host}:{port}'


class LiveView:
    """A Foxglove WebSocket server the recorder forwards its messages to.

    ``LiveView(host, port)`` starts the server (RuntimeError if it cannot listen, e.g. the
    port is taken; port 0 picks a free one, ``.port`` says which); ``add_topic`` advertises a
    topic, ``forward`` logs one serialized message, ``close`` stops the server. After
    ``close`` (or a failure) ``forward`` does nothing.
    """

    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, *,
                 name: str = SERVER_NAME, warn: Callable[[str], None] | None = None):
        import foxglove
        self._foxglove = foxglove
        self._warn = warn or _log.warning
        # A context of its own: channels reach this server only (not the SDK's global
        # context, which another view or library in the process may use).
        self._context = foxglove.Context()
        self._server = foxglove.start_server(name=name, host=host, port=int(port),
                                             context=self._context)
        self.host = host
        self.port = int(self._server.port)
        self._channels: dict = {}
        self.closed = False
        self.failures = 0              # messages the SDK refused (the first one is logged)

    @property
    def url(self) -> str:
        host = f'[{self.host}]' if ':' in self.host else self.host
        return f'ws://{host}:{self.port}'

    @property
    def topics(self) -> list[str]:
        return list(self._channels)

    def add_topic(self, topic: str, type_name: str) -> bool:
        """Advertise ``topic`` (once; later calls are no-ops) with ``type_name``'s ros2msg
        schema as the bag stores it. False (and a warning) if it could not be added."""
        if self.closed or topic in self._channels:
            return not self.closed
        try:
            full = full_type_name(type_name)
            schema = self._foxglove.Schema(name=full, encoding='ros2msg',
                                           data=message_definition(full).encode())
            self._channels[topic] = self._foxglove.Channel(
                topic, message_encoding='cdr', schema=schema, context=self._context)
        except Exception as exc:  # noqa: BLE001 - the view is optional, the bag is not
            self._warn(f'live view: {topic} not shown ({type(exc).__name__}: {exc})')
            return False
        return True

    def forward(self, topic: str, data, stamp_ns: int) -> None:
        """Log the serialized message ``data`` on ``topic`` with log time ``stamp_ns``
        (a topic not added is ignored). Never raises; returns without waiting for clients."""
        channel = self._channels.get(topic)
        if channel is None or self.closed:
            return
        try:
            channel.log(data if type(data) is bytes else bytes(data), log_time=int(stamp_ns))
        except Exception as exc:  # noqa: BLE001 - a viewer never changes the flight
            self.failures += 1
            if self.failures == 1:
                self._warn(f'live view: a message on {topic} was not forwarded '
                           f'({type(exc).__name__}: {exc}); later failures are counted only')

    def close(self) -> None:
        """Stop the server and close the channels (idempotent, never raises)."""
        if self.closed:
            return
        self.closed = True
        for channel in self._channels.values():
            try:
                channel.close()
            except Exception:  # noqa: BLE001
                pass
        try:
            self._server.stop()
        except Exception as exc:  # noqa: BLE001
            self._warn(f'live view: stopping the server failed ({type(exc).__name__}: {exc})')

    def __enter__(self) -> LiveView:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
