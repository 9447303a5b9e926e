"""ASGI middleware: a hard limit on request bodies, enforced before any route parses them."""

from __future__ import annotations

from typing import Any

from backend.server.errors import PayloadTooLargeError, error_body

Scope = dict[str, Any]
Message = dict[str, Any]


class BodySizeLimit:
    """Refuse bodies above ``max_bytes`` with 413 (declared or streamed), before the app sees them.

    Bodies are small (tens of kilobytes), so the body is read whole here and handed on in one message.
    """

    def __init__(self, app: Any, max_bytes: int):
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope: Scope, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        declared = dict(scope.get("headers") or []).get(b"content-length")
        if declared is not None:
            if not declared.isdigit():
                await error_body(400, "bad_content_length", "Content-Length is not a number")(scope, receive, send)
                return
            if int(declared) > self.max_bytes:
                await self._too_large(scope, receive, send)
                return
        chunks: list[bytes] = []
        total = 0
        more = True
        while more:
            message = await receive()
            if message["type"] == "http.disconnect":
                return
            body = message.get("body", b"")
            total += len(body)
            if total > self.max_bytes:
                await self._too_large(scope, receive, send)
                return
            chunks.append(body)
            more = message.get("more_body", False)
        delivered = False

        async def replay() -> Message:
            nonlocal delivered
            if not delivered:
                delivered = True
                return {"type": "http.request", "body": b"".join(chunks), "more_body": False}
            return await receive()

        await self.app(scope, replay, send)

    async def _too_large(self, scope: Scope, receive: Any, send: Any) -> None:
        detail = f"request body larger than {self.max_bytes} bytes"
        error = PayloadTooLargeError(detail)
        await error_body(error.status_code, error.code, error.detail)(scope, receive, send)
