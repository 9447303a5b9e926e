"""How uvicorn serves the app: a deadline for every request's head, and logs that carry no secrets.

uvicorn times out idle keep-alive connections but not a request whose line and headers arrive slowly (or
never end): a few hundred such connections ("slowloris") would hold the server's sockets indefinitely.
:func:`header_timeout_protocol` gives uvicorn's h11 protocol a deadline from the connection's start (and
from the first byte of each later request on it) to the end of the request's headers; past it the client
gets 408 and the connection is closed (what nginx's ``client_header_timeout`` and Apache's
``mod_reqtimeout`` do). Bodies have their own deadline in :class:`backend.server.middleware.BodySizeLimit`.
A request h11 cannot parse gets the server's JSON error shape (400 ``malformed_http``), not plain text.

Invitation links carry a one-time code and Prolific links the participant's ids in their query string, and
uvicorn's access log writes each request's path with its query: :class:`RedactQuery` replaces those values
before any handler sees the record.
"""

from __future__ import annotations

import asyncio
import copy
import json
import logging
import re
from typing import Any

import h11
from uvicorn.config import LOGGING_CONFIG
from uvicorn.protocols.http.h11_impl import H11Protocol

SECRET_QUERY_KEYS = ("code", "PROLIFIC_PID", "SESSION_ID", "STUDY_ID")
_SECRET_QUERY = re.compile(r"([?&](?:" + "|".join(SECRET_QUERY_KEYS) + r")=)[^&\s\"]*", re.IGNORECASE)
REDACTED = "[redacted]"


def redact_query(text: str) -> str:
    """``text`` with the values of :data:`SECRET_QUERY_KEYS` in any query string replaced."""
    return _SECRET_QUERY.sub(r"\1" + REDACTED, text)


class RedactQuery(logging.Filter):
    """Redacts link codes and Prolific ids from a log record's message and arguments (it never drops one)."""

    def filter(self, record: logging.LogRecord) -> bool:
        if isinstance(record.msg, str):
            record.msg = redact_query(record.msg)
        if isinstance(record.args, tuple):
            record.args = tuple(redact_query(arg) if isinstance(arg, str) else arg for arg in record.args)
        return True


def log_config() -> dict[str, Any]:
    """uvicorn's logging configuration with :class:`RedactQuery` on its access and error handlers."""
    config = copy.deepcopy(LOGGING_CONFIG)
    config.setdefault("filters", {})["redact_query"] = {"()": f"{__name__}.RedactQuery"}
    for handler in config["handlers"].values():
        handler.setdefault("filters", []).append("redact_query")
    return config


_TIMEOUT_BODY = json.dumps(
    {"error": "request_timeout", "detail": "the request's headers did not arrive in time"}
).encode()
_TIMEOUT_RESPONSE = (
    b"HTTP/1.1 408 Request Timeout\r\ncontent-type: application/json\r\nconnection: close\r\n"
    + f"content-length: {len(_TIMEOUT_BODY)}\r\n\r\n".encode()
    + _TIMEOUT_BODY
)


class _HeaderDeadlineProtocol(H11Protocol):
    """uvicorn's h11 protocol, closing connections whose request head is not complete within the deadline."""

    header_timeout_s: float = 10.0
    _head_timer: asyncio.TimerHandle | None = None

    # ignored override: uvicorn's H11Protocol narrows BaseProtocol's BaseTransport to Transport the same way
    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self._arm()

    def data_received(self, data: bytes) -> None:
        super().data_received(data)
        waiting_for_head = self.conn.their_state is h11.IDLE and self.transport.get_protocol() is self
        if not waiting_for_head:
            self._disarm()  # the head is complete (or the socket became a WebSocket)
        elif self._head_timer is None:
            self._arm()  # the first bytes of the next request on a kept-alive connection

    def connection_lost(self, exc: Exception | None) -> None:
        self._disarm()
        super().connection_lost(exc)

    def _arm(self) -> None:
        self._disarm()
        self._head_timer = self.loop.call_later(self.header_timeout_s, self._head_timed_out)

    def _disarm(self) -> None:
        if self._head_timer is not None:
            self._head_timer.cancel()
            self._head_timer = None

    def send_400_response(self, msg: str) -> None:
        """uvicorn's answer to a request h11 cannot parse, in the server's one error shape (JSON)."""
        body = json.dumps({"error": "malformed_http", "detail": msg}).encode()
        headers = [
            (b"content-type", b"application/json"),
            (b"content-length", str(len(body)).encode()),
            (b"connection", b"close"),
        ]
        self.transport.write(self.conn.send(h11.Response(status_code=400, headers=headers, reason=b"Bad Request")))
        self.transport.write(self.conn.send(h11.Data(data=body)))
        self.transport.write(self.conn.send(h11.EndOfMessage()))
        self.transport.close()

    def _head_timed_out(self) -> None:
        self._head_timer = None
        if self.conn.their_state is h11.IDLE and not self.transport.is_closing():
            self.logger.info("closing a connection whose request headers took longer than %g s", self.header_timeout_s)
            self.transport.write(_TIMEOUT_RESPONSE)
            self.transport.close()


def header_timeout_protocol(timeout_s: float) -> type[H11Protocol]:
    """uvicorn's ``http`` protocol class with a deadline of ``timeout_s`` for each request's head."""
    return type("HeaderDeadlineProtocol", (_HeaderDeadlineProtocol,), {"header_timeout_s": timeout_s})
