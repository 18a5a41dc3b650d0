"""What every request passes before a route sees it, and the JSON parsing of request bodies.

- Host allow-list (``ERSIM_ALLOWED_HOSTS``): a page that rebinds its DNS name to 127.0.0.1 sends its own
  name as Host and is refused (400).
- Cross-origin writes: a POST, PUT, PATCH or DELETE whose ``Origin`` is not the server itself is refused
  (403), so a web page the user opens cannot queue or cancel jobs.
- A body must be declared ``application/json`` (or ``+json``), else 415: HTML forms and ``text/plain``
  fetches, which browsers send cross-site without asking, never reach a route.
- Bodies larger than ``ERSIM_MAX_BODY_BYTES`` get 413: by their Content-Length before anything is read,
  a chunked body as soon as its bytes pass the limit.
"""

from __future__ import annotations

import json
from urllib.parse import urlsplit

from starlette.datastructures import Headers
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from server.errors import ApiError, problem
from server.settings import Settings

UNSAFE_METHODS = frozenset({"POST", "PUT", "PATCH", "DELETE"})


def host_name(authority: str) -> str:
    """The host of a Host header value or URL authority, lower case, without port or IPv6 brackets."""
    authority = authority.strip().lower()
    if authority.startswith("["):
        return authority[1 : authority.find("]")] if "]" in authority else authority
    return authority.rsplit(":", 1)[0] if authority.count(":") == 1 else authority


def is_json(content_type: str) -> bool:
    media_type = content_type.split(";", 1)[0].strip().lower()
    return media_type == "application/json" or (media_type.startswith("application/") and media_type.endswith("+json"))


class RequestGuard:
    """ASGI middleware enforcing the rules of the module docstring."""

    def __init__(self, app: ASGIApp, settings: Settings):
        self.app = app
        self.allowed_hosts = settings.resolved_allowed_hosts
        self.max_body_bytes = settings.max_body_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = Headers(scope=scope)
        refusal = self._refusal(scope["method"], headers)
        if refusal is not None:
            await problem(*refusal)(scope, receive, send)
            return
        if "content-length" not in headers and "transfer-encoding" not in headers:
            await self.app(scope, receive, send)
            return
        body = bytearray()
        while True:  # the body, up to the limit; then replayed to the app
            message = await receive()
            if message["type"] == "http.disconnect":
                return
            body += message.get("body", b"")
            if len(body) > self.max_body_bytes:
                await problem(413, self._too_large())(scope, receive, send)
                return
            if not message.get("more_body", False):
                break
        if body and not is_json(headers.get("content-type", "")):
            await problem(415, self._not_json(headers))(scope, receive, send)
            return
        replayed = False

        async def replay() -> Message:
            nonlocal replayed
            if replayed:
                return await receive()
            replayed = True
            return {"type": "http.request", "body": bytes(body), "more_body": False}

        await self.app(scope, replay, send)

    def _refusal(self, method: str, headers: Headers) -> tuple[int, str] | None:
        host = headers.get("host", "")
        if self.allowed_hosts is not None and host_name(host) not in self.allowed_hosts:
            return 400, f"Host {host!r} is not served here (allowed: {', '.join(sorted(self.allowed_hosts))}; "
            "set ERSIM_ALLOWED_HOSTS)"
        origin = headers.get("origin")
        if method in UNSAFE_METHODS and origin is not None and urlsplit(origin).netloc.lower() != host.lower():
            return 403, f"cross-origin {method} from {origin!r} refused: send requests from this server's own pages"
        if "content-type" in headers and not is_json(headers["content-type"]) and method in UNSAFE_METHODS:
            return 415, self._not_json(headers)
        length = headers.get("content-length")
        if length is not None and length.isdigit() and int(length) > self.max_body_bytes:
            return 413, self._too_large()
        return None

    def _too_large(self) -> str:
        return f"request body exceeds the limit of {self.max_body_bytes} bytes (ERSIM_MAX_BODY_BYTES)"

    @staticmethod
    def _not_json(headers: Headers) -> str:
        given = headers.get("content-type")
        return (
            f"request bodies must be application/json (got {given!r})"
            if given
            else ("request bodies must be application/json (no Content-Type given)")
        )


def parse_json(raw: bytes):
    """The JSON document of a request body; 400 for invalid JSON, and for nesting too deep to parse."""
    try:
        return json.loads(raw)
    except ValueError as exc:  # also bad UTF-8, and integers longer than Python converts
        raise ApiError(400, f"request body is not valid JSON: {exc}") from exc
    except RecursionError as exc:
        raise ApiError(400, "request body is nested too deeply to be a job or sweep") from exc
