"""ASGI middleware: limits on request bodies (size and time) and security headers on every response."""

from __future__ import annotations

import asyncio
import time
from typing import Any

from backend.server.errors import PayloadTooLargeError, RequestTimeoutError, error_body

Scope = dict[str, Any]
Message = dict[str, Any]


class BodySizeLimit:
    """Refuse bodies above ``max_bytes`` with 413 (declared or streamed), and bodies that take longer than
    ``timeout_s`` to arrive with 408 (a slow client holds a worker thread and a database connection), before
    the app sees them.

    Bodies are small (tens of kilobytes), so the body is read whole here and handed on in one message.
    """

    def __init__(self, app: Any, max_bytes: int, timeout_s: float):
        self.app = app
        self.max_bytes = max_bytes
        self.timeout_s = timeout_s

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
        deadline = time.monotonic() + self.timeout_s
        while more:
            try:
                message = await asyncio.wait_for(receive(), max(0.0, deadline - time.monotonic()))
            except TimeoutError:
                error = RequestTimeoutError(f"the request body did not arrive within {self.timeout_s:g} s")
                await error_body(error.status_code, error.code, error.detail, headers={"Connection": "close"})(
                    scope, receive, send
                )
                return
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


CONTENT_SECURITY_POLICY = (
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data: blob:; connect-src 'self'; "
    "font-src 'self'; object-src 'none'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'"
)
"""Everything from this origin only: the app is built without inline scripts or styles and loads nothing
from elsewhere (frames are blob: images, the favicon a data: URL); no site may frame it."""

DOCS_CONTENT_SECURITY_POLICY = (
    "default-src 'self'; script-src 'self' 'unsafe-inline' https://cdn.jsdelivr.net; "
    "style-src 'self' https://cdn.jsdelivr.net; img-src 'self' data: https://fastapi.tiangolo.com; "
    "connect-src 'self'; object-src 'none'; base-uri 'none'; frame-ancestors 'none'"
)
"""Swagger UI's page (only with ``api_docs``, on a loopback host): its scripts come from its CDN."""

SECURITY_HEADERS = {
    b"x-content-type-options": b"nosniff",
    b"x-frame-options": b"DENY",
    b"referrer-policy": b"no-referrer",
    b"cross-origin-opener-policy": b"same-origin",
    b"cross-origin-resource-policy": b"same-origin",
    b"permissions-policy": b"camera=(), microphone=(), geolocation=(), payment=(), usb=()",
}
"""OWASP Secure Headers Project's recommendations for an app that no other site embeds. no-referrer also
keeps study links (Prolific ids) out of the Referer sent with the completion redirect."""

HSTS = b"max-age=31536000; includeSubDomains"


class SecurityHeaders:
    """Add the security headers to every HTTP response (a route's own value of a header wins).

    HSTS is sent when the request came over https (directly, or per a trusted proxy's X-Forwarded-Proto)
    or the server's public URL is https. API responses are not stored by caches (tokens, personal data).
    """

    def __init__(self, app: Any, *, https: bool, docs_path: str | None):
        self.app = app
        self.https = https
        self.docs_path = docs_path

    async def __call__(self, scope: Scope, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        path: str = scope.get("path", "")
        extra = dict(SECURITY_HEADERS)
        docs = self.docs_path is not None and path in (self.docs_path, "/docs/oauth2-redirect")
        extra[b"content-security-policy"] = (DOCS_CONTENT_SECURITY_POLICY if docs else CONTENT_SECURITY_POLICY).encode()
        if self.https or scope.get("scheme") == "https":
            extra[b"strict-transport-security"] = HSTS
        if path.startswith("/api/"):
            extra[b"cache-control"] = b"no-store"

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", []))
                present = {name.lower() for name, _ in headers}
                headers += [(name, value) for name, value in extra.items() if name not in present]
                message = {**message, "headers": headers}
            await send(message)

        await self.app(scope, receive, send_with_headers)
