"""The server's front door: each request is authenticated and its body bounded before a byte
of the body is read.

FastAPI reads and parses a JSON body before it runs a route's dependencies, so a stranger's
4.8 MB batch with a wrong token would be parsed (holding the event loop for everyone) before
being refused. This ASGI middleware answers 401/403 from the headers alone, 413 from the
declared length or from the bytes as they arrive, and hands the route a body it has read in
full and within its limit.
"""

from __future__ import annotations

import hmac
import json

from study_app.sessions import StudyError

KIB = 1024
# The most bytes a request body may have, per route (docs/study.md). Text answers are two
# fields of at most 10,000 characters, up to 4 bytes each in UTF-8, and JSON escapes.
BODY_LIMITS = {
    "/api/session/submit": 256 * KIB,
    "/api/session/events": 256 * KIB,
    "/api/session/poses": 512 * KIB,
}
DEFAULT_LIMIT = 4 * KIB
PARTICIPANT = ("/api/session/", "/api/stimulus/", "/api/character")
EXPERIMENTER = ("/api/participants", "/api/export")


async def _answer(send, status: int, detail: str) -> None:
    body = json.dumps({"detail": detail}).encode()
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/json"),
                            (b"content-length", str(len(body)).encode()), (b"connection", b"close")]})
    await send({"type": "http.response.body", "body": body})


def too_large(limit: int) -> str:
    return f"the body is over {limit // KIB} KiB, this route's limit"


class Gate:
    def __init__(self, app, study, experimenter_token: str):
        self.app, self.study = app, study
        self.experimenter = f"Bearer {experimenter_token}".encode()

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

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        path = scope["path"]
        headers = dict(scope["headers"])
        refused = self.refusal(path, headers.get(b"authorization", b""))
        if refused:
            return await _answer(send, *refused)
        limit = BODY_LIMITS.get(path, DEFAULT_LIMIT)
        declared = headers.get(b"content-length")
        if declared is not None:
            try:
                if int(declared) > limit:
                    return await _answer(send, 413, too_large(limit))
            except ValueError:
                return await _answer(send, 400, "Content-Length is not a number")
        if scope["method"] in ("GET", "HEAD", "OPTIONS"):
            return await self.app(scope, receive, send)
        chunks, size = [], 0
        while True:
            message = await receive()
            if message["type"] == "http.disconnect":
                return None
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > limit:
                return await _answer(send, 413, too_large(limit))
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
