"""Schemathesis against the study server's own OpenAPI schema: no input makes it answer 5xx.
Also the TLS mode, over a real HTTPS connection."""

import ssl
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from study_server import TOKEN, Server

LIPSYNC = Path(sys.executable).with_name("lipsync")


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    from stimuli.build import build_set
    root = tmp_path_factory.mktemp("fuzz")
    build_set(None, root / "stimuli", render=False)
    s = Server(root / "stimuli", root / "data").start()
    yield s
    s.kill()


def test_no_server_errors(live):
    """Every operation, with inputs generated from its schema, answered below 500."""
    schema = schemathesis.openapi.from_url(f"http://127.0.0.1:{live.port}/openapi.json")
    token = live.call("POST", "/api/participants", TOKEN, {})[1]["token"]
    checked = 0
    def fuzz(op):
        auth = token if op.path.startswith(("/api/session", "/api/stimulus")) else TOKEN

        @given(case=op.as_strategy())
        @settings(max_examples=30, deadline=None, suppress_health_check=list(HealthCheck), database=None)
        def run(case):
            response = case.call(headers={**(case.headers or {}), "Authorization": f"Bearer {auth}"}, timeout=20)
            assert response.status_code < 500, (op.path, case.body, response.text[:200])

        run()

    for result in schema.get_all_operations():
        fuzz(result.ok())
        checked += 1
    assert checked >= 8


def test_tls(tmp_path):
    from stimuli.build import build_set
    build_set(None, tmp_path / "stimuli", render=False)
    port = 18999
    log = tmp_path / "server.log"
    with open(log, "w") as out:
        proc = subprocess.Popen([LIPSYNC, "study", "serve", "--stimuli", tmp_path / "stimuli", "--data", tmp_path / "data",
                                 "--port", str(port), "--tls", "--experimenter-token", TOKEN],
                                stdout=out, stderr=subprocess.STDOUT, text=True)
    try:
        ctx = ssl.create_default_context(cafile=None)
        for _ in range(200):
            cert = tmp_path / "data" / "tls-cert.pem"
            if cert.exists():
                break
            time.sleep(0.05)
        ctx.load_verify_locations(cert)
        for _ in range(200):
            try:
                with urllib.request.urlopen(f"https://127.0.0.1:{port}/dashboard", context=ctx, timeout=2) as r:
                    assert r.status == 200 and b"Study dashboard" in r.read()
                break
            except OSError:
                time.sleep(0.05)
        else:
            raise AssertionError(log.read_text())
    finally:
        proc.kill()
        proc.wait()
