"""The server's front door: each request is checked for its Host and method, authenticated and
its body bounded before a byte of the body is read, and every answer carries the security
headers.

FastAPI reads and parses a JSON body before it runs a route's dependencies, so a stranger's
4.8 MB batch with a wrong token would be parsed (holding the event loop for everyone) before
being refused. This ASGI middleware answers 401/403 from the headers alone, 413 from the
declared length or from the bytes as they arrive, and hands the route a body it has read in
full and within its limit. An early answer leaves the connection open while the rest of the
body (up to `DRAIN_MAX`) is read and discarded: a client that writes its whole body before
reading would otherwise meet a reset connection instead of the answer.
"""

from __future__ import annotations

import hmac
import ipaddress
import json

from starlette.routing import Match

from study_app.sessions import StudyError
from study_app.store import RETRY_AFTER, StorageError

KIB = 1024
# The most bytes a request body may have, per route (docs/study.md). Text answers are two
# fields of at most 10,000 characters, up to 4 bytes each in UTF-8, and JSON escapes.
BODY_LIMITS = {
    "/api/session/submit": 256 * KIB,
    "/api/session/events": 256 * KIB,
    "/api/session/poses": 512 * KIB,
}
DEFAULT_LIMIT = 4 * KIB
#: The most bytes of a refused body read (and discarded) before the answer; past it the
#: connection closes without reading on.
DRAIN_MAX = 1024 * KIB
PARTICIPANT = ("/api/session/", "/api/stimulus/", "/api/character")
EXPERIMENTER = ("/api/participants", "/api/export", "/api/health")
KNOWN_METHODS = {"GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS"}

# The pages load only what the server itself serves: scripts from their files (the
# dashboard's one inline script by its hash), textures decoded from blob: URLs, no frames.
CSP = ("default-src 'self'; script-src 'self'{scripts}; style-src 'self' 'unsafe-inline'; "
       "img-src 'self' data: blob:; media-src 'self' blob:; connect-src 'self' data: blob:; "
       "worker-src 'self' blob:; object-src 'none'; base-uri 'none'; form-action 'self'; "
       "frame-ancestors 'none'")


def security_headers(script_hashes: tuple[str, ...] = ()) -> list[tuple[bytes, bytes]]:
    scripts = "".join(f" 'sha256-{h}'" for h in script_hashes)
    return [(b"content-security-policy", CSP.format(scripts=scripts).encode()),
            (b"x-content-type-options", b"nosniff"), (b"referrer-policy", b"no-referrer"),
            (b"x-frame-options", b"DENY"), (b"cross-origin-opener-policy", b"same-origin")]


def _host_name(host: bytes) -> str:
    text = host.decode("latin-1").strip().lower()
    if text.startswith("["):  # [::1]:8765
        return text[1:text.find("]")] if "]" in text else text
    return text.rsplit(":", 1)[0] if text.count(":") == 1 else text


def host_allowed(name: str, allowed: set[str]) -> bool:
    """A request's Host is one of ``allowed`` or an IP address: a DNS-rebinding page reaches
    this server under its own domain name, never under an address."""
    if name in allowed:
        return True
    try:
        ipaddress.ip_address(name)
        return True
    except ValueError:
        return False


async def _answer(send, status: int, detail: str, extra: list | None = None, body: dict | None = None,
                  close: bool = False) -> None:
    """A JSON answer from the gate. Unless ``close``, the connection stays open behind it, so
    the server (uvicorn) reads and discards the rest of a body the gate refused, and a client
    that writes all of it before reading still gets the answer."""
    data = json.dumps(body or {"detail": detail}).encode()
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/json"),
                            (b"content-length", str(len(data)).encode()),
                            *(extra or []), *([(b"connection", b"close")] if close else [])]})
    await send({"type": "http.response.body", "body": data})


PAUSED_HEADERS = [(b"retry-after", str(RETRY_AFTER).encode())]


def paused_body(e: StorageError) -> dict:
    """The answer to a request the disk refused: the study is paused, nothing was stored."""
    return {"detail": f"the study is paused: the disk refused the write ({e.reason}); nothing of this "
                      "request was stored, try again shortly", "reason": e.reason, "paused": True}


def too_large(limit: int) -> str:
    return f"the body is over {limit // KIB} KiB, this route's limit"


class Gate:
    def __init__(self, app, study, experimenter_token: str, router=None, allowed_hosts=None,
                 script_hashes: tuple[str, ...] = ()):
        self.app, self.study, self.router = app, study, router
        self.experimenter = f"Bearer {experimenter_token}".encode()
        self.allowed_hosts = None if allowed_hosts is None else {h.lower() for h in allowed_hosts}
        self.headers = security_headers(script_hashes)

    def refusal(self, path: str, auth: bytes) -> tuple[int, str] | None:
        if path.startswith(PARTICIPANT):
            if not auth.startswith(b"Bearer "):
                return 401, "missing session token"
            try:
                self.study.participant(auth[7:].decode("utf-8", "replace"))
            except StudyError as e:
                return e.status, str(e)
        elif path.startswith(EXPERIMENTER) and not hmac.compare_digest(auth, self.experimenter):
            return 403, "experimenter token required"
        return None

    def allowed_methods(self, scope) -> list[str] | None:
        """The methods the routes at this path take, or None where no route has the path."""
        if self.router is None:
            return None
        methods: set[str] = set()
        for route in self.router.routes:
            match, _ = route.matches({**scope, "method": "GET"})
            if match != Match.NONE:
                methods |= set(getattr(route, "methods", None) or ())
        return sorted(methods | {"OPTIONS"}) if methods else None

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)

        async def secured(message):
            if message["type"] == "http.response.start":
                have = {k.lower() for k, _ in message.get("headers", [])}
                message = {**message, "headers": [*message.get("headers", []),
                                                  *[(k, v) for k, v in self.headers if k not in have]]}
            await send(message)

        return await self._checked(scope, receive, secured)

    async def _checked(self, scope, receive, send):
        path, method = scope["path"], scope["method"]
        headers = dict(scope["headers"])
        chunked = b"chunked" in headers.get(b"transfer-encoding", b"").lower()
        declared_raw = headers.get(b"content-length")
        try:
            declared = None if declared_raw is None else int(declared_raw)
        except ValueError:
            return await _answer(send, 400, "Content-Length is not a number", close=True)
        # A refused body over DRAIN_MAX, or of unknown length, is not read on: the answer closes.
        close = chunked if declared is None else declared > DRAIN_MAX
        if self.allowed_hosts is not None and not host_allowed(_host_name(headers.get(b"host", b"")),
                                                               self.allowed_hosts):
            return await _answer(send, 421, "this server does not answer to that host name (use its "
                                 "address, or serve with --tls-name NAME)", close=close)
        # Every route takes GET or POST: only other methods need the route table (off the hot path).
        allowed = None if method in ("GET", "POST") else self.allowed_methods(scope)
        if method not in KNOWN_METHODS or (allowed is not None and method not in allowed
                                           and not (method == "HEAD" and "GET" in allowed)):
            allow = ", ".join(allowed or ["GET", "HEAD", "OPTIONS"])
            return await _answer(send, 405, f"{method} is not allowed here", [(b"allow", allow.encode())],
                                 close=close)
        if method == "OPTIONS" and allowed is not None:
            await send({"type": "http.response.start", "status": 204,
                        "headers": [(b"allow", ", ".join(allowed).encode()), (b"content-length", b"0")]})
            return await send({"type": "http.response.body", "body": b""})
        try:
            refused = self.refusal(path, headers.get(b"authorization", b""))
        except StorageError as e:
            return await _answer(send, 503, "", PAUSED_HEADERS, paused_body(e), close=close)
        if refused:
            return await _answer(send, *refused, close=close)
        limit = BODY_LIMITS.get(path, DEFAULT_LIMIT)
        if declared is not None and declared > limit:
            return await _answer(send, 413, too_large(limit), close=close)
        if method in ("GET", "HEAD"):
            return await self.app(scope, receive, send)
        chunks, size = [], 0
        while True:
            message = await receive()
            if message["type"] == "http.disconnect":
                return None
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > limit:
                return await _answer(send, 413, too_large(limit), close=True)
            chunks.append(chunk)
            if not message.get("more_body"):
                break
        body, delivered = b"".join(chunks), False

        async def replay():
            nonlocal delivered
            if delivered:
                return await receive()  # the disconnect, when it comes
            delivered = True
            return {"type": "http.request", "body": body, "more_body": False}

        return await self.app(scope, replay, send)
