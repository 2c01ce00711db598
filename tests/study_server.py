"""A real study server process on loopback, for the tests that talk to it over HTTP."""

import json
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

LIPSYNC = Path(sys.executable).with_name("lipsync")
TOKEN = "experimenter-secret"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_until_up(url: str, log: Path, tries: int = 200) -> None:
    """Poll ``url`` until the server answers; its log in the error if it never does."""
    for _ in range(tries):
        try:
            urllib.request.urlopen(url, timeout=1)
            return
        except OSError:  # URLError and refused connections
            time.sleep(0.05)
    raise RuntimeError(Path(log).read_text())


class Server:
    def __init__(self, stimuli, data, protocol=None):
        self.stimuli, self.data, self.port, self.proc = stimuli, data, free_port(), None
        self.protocol = protocol

    def start(self):
        # The server's output goes to a file: an undrained pipe would block its logging, and so it.
        Path(self.data).mkdir(parents=True, exist_ok=True)
        self.log = Path(self.data) / "server.log"
        with open(self.log, "a") as log:  # the child keeps its own copy of the descriptor
            self.proc = subprocess.Popen([LIPSYNC, "study", "serve", "--stimuli", self.stimuli, "--data", self.data,
                                          "--port", str(self.port), "--experimenter-token", TOKEN,
                                          *(["--protocol", self.protocol] if self.protocol else [])],
                                         stdout=log, stderr=subprocess.STDOUT, text=True)
        wait_until_up(f"http://127.0.0.1:{self.port}/openapi.json", self.log)
        return self

    def kill(self):
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait()

    def call(self, method, path, token=None, body=None, raw=False):
        req = urllib.request.Request(f"http://127.0.0.1:{self.port}{path}", method=method,
                                     data=None if body is None else json.dumps(body).encode(),
                                     headers={"Content-Type": "application/json",
                                              **({"Authorization": f"Bearer {token}"} if token else {})})
        try:
            with urllib.request.urlopen(req, timeout=10) as r:
                data = r.read()
                return r.status, (data if raw else json.loads(data))
        except urllib.error.HTTPError as e:
            return e.code, json.loads(e.read() or b"{}")

    def answer(self, token, nxt, submission_id):
        """Answer the unit ``nxt`` as a participant would: a trial's phrase is played first
        (the client's 'play' event, which the protocol requires), then the answer goes in."""
        from study_driver import answer_for

        class U:
            kind, payload, name = nxt["kind"], nxt["payload"], nxt["unit"]

        if nxt["kind"] == "trial":
            code, _ = self.call("POST", "/api/session/events", token, {
                "batch_id": f"play-{submission_id}"[:64], "unit": nxt["unit"],
                "items": [{"kind": "play", "t": 1.0}]})
            if code != 200:
                return code, {"detail": "the play event was refused"}
        return self.call("POST", "/api/session/submit", token,
                         {"submission_id": submission_id, "unit": nxt["unit"], "answer": answer_for(U)})
