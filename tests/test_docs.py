"""The docs cannot drift: every shell block in README.md and docs/*.md is run, and every command
synopsis names real commands and options.

Conventions (docs/README of the conventions is docs/architecture.md, "Writing docs"):
- a ```sh block is run, line by line (a trailing backslash continues a line, a heredoc goes
  with its command), in one fresh folder
  per page, blocks in page order, so a later block may use what an earlier one wrote; each command
  must exit 0, or the code a trailing ``# exits N`` names;
- a command whose comment says ``Ctrl-C stops`` starts a server: it must print its http:// address, answer
  a GET there with 200, and stop on Ctrl-C (SIGINT);
- a ```text block is not run (a synopsis, or a benchmark too long for the suite); each of its
  lines that starts with ``lipsync`` must name a real command and only options that command has,
  a ``make`` line a target of the Makefile, a ``python benchmarks/X.py`` line a script that
  takes the options shown;
- a ```python block marked ```python run is run as a script in the page's folder;
- no other shell-like fence (bash, console, shell): a command there would never be checked.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from conftest import ROOT
from lipsync_core.command import build_parser

BIN = Path(sys.executable).parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^```([^\n`]*)\n(.*?)^```\s*$", re.S | re.M)
# `make test` is the command that runs this test (CI's .ci/run): running it here would recurse
NOT_RUN_HERE = {"make test"}


def blocks(page: Path) -> list[tuple[str, str, int]]:
    """(info string, body, line number) of each fenced block."""
    text = page.read_text(encoding="utf-8")
    return [(m.group(1).strip(), m.group(2), text.count("\n", 0, m.start()) + 2)
            for m in FENCE.finditer(text)]


def commands(body: str) -> list[str]:
    """A shell block's commands: a trailing backslash continues a line, a heredoc
    (``cat > f <<'EOF'`` ... ``EOF``) belongs to its command, comment lines are dropped."""
    out, cur, lines = [], "", body.splitlines()
    i = 0
    while i < len(lines):
        cur += lines[i].rstrip()
        i += 1
        if cur.endswith("\\"):
            cur = cur[:-1] + " "
            continue
        here = re.search(r"<<-?\s*'?(\w+)'?", cur)
        if here:
            while i < len(lines) and lines[i].strip() != here.group(1):
                cur += "\n" + lines[i]
                i += 1
            cur += "\n" + here.group(1)
            i += 1
        if cur.strip() and not cur.lstrip().startswith("#"):
            out.append(cur.strip())
        cur = ""
    return out


def test_pages_exist_and_link_from_the_readme():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    names = {p.name for p in PAGES[1:]}
    for page in ("architecture.md", "formats.md", "methods.md", "speech.md", "character.md",
                 "stimuli.md", "study.md", "analysis.md", "benchmarks.md"):
        assert page in names, page
    for name in names:
        assert f"docs/{name}" in readme, f"README.md does not link docs/{name}"
    assert len(readme.splitlines()) < 120, "the README is the newcomer's page: keep it short"


def test_no_unchecked_shell_fences():
    for page in PAGES:
        for info, _, line in blocks(page):
            lang = info.split()[0] if info else ""
            assert lang not in ("bash", "console", "shell", "shell-session", "zsh"), \
                f"{page.name}:{line}: use ```sh (run by this test) or ```text (a synopsis)"


def _sub_parsers(parser):
    for a in parser._actions:
        if a.dest == "command" or getattr(a, "choices", None) and isinstance(a.choices, dict):
            return a.choices
    return {}


def _resolve(words: list[str], parser, aliases):
    """The subparser a synopsis line names, and how many words named it."""
    for n in (3, 2):
        if tuple(words[1:n]) in aliases:
            return _sub_parsers(parser)[aliases[tuple(words[1:n])]], n
    p, used = parser, 1
    for w in words[1:3]:
        subs = _sub_parsers(p)
        if w not in subs:
            break
        p, used = subs[w], used + 1
    return (p, used) if used > 1 else (None, used)


def _make_targets() -> set[str]:
    text = (ROOT / "Makefile").read_text(encoding="utf-8")
    return {m.group(1) for m in re.finditer(r"^([\w-]+):", text, re.M)}


def test_synopses_name_real_commands_and_options():
    parser, aliases = build_parser()
    targets = _make_targets()
    checked = 0
    for page in PAGES:
        for info, body, line in blocks(page):
            if info != "text":
                continue
            for i, cmd in enumerate(commands(body)):
                words = cmd.split(" #")[0].split()
                where = f"{page.name}:{line + i}"
                if words[0] == "make":
                    assert words[1] in targets, f"{where}: no make target {words[1]!r}"
                    checked += 1
                    continue
                if words[0].endswith("python") and words[1].startswith("benchmarks/"):
                    script = ROOT / words[1]
                    assert script.exists(), f"{where}: no {words[1]}"
                    r = subprocess.run([sys.executable, script, "--help"], capture_output=True,
                                       text=True, timeout=120, cwd=ROOT)
                    assert r.returncode == 0, f"{where}: {words[1]} --help: {r.stderr[-500:]}"
                    for opt in re.findall(r"(?<![\w-])(--[a-zA-Z][\w-]*)", " ".join(words[2:])):
                        assert opt in r.stdout, f"{where}: {words[1]} has no {opt}"
                    checked += 1
                    continue
                if words[0] != "lipsync":
                    continue
                sub, used = _resolve(words, parser, aliases)
                assert sub is not None, f"{where}: no command {' '.join(words[:2])!r}"
                known = {o for a in sub._actions for o in a.option_strings}
                for opt in re.findall(r"(?<![\w-])(--?[a-zA-Z][\w-]*)", " ".join(words)):
                    assert opt in known, f"{where}: {' '.join(words[:used])} has no {opt}"
                checked += 1
    assert checked >= 25


def _serve(cmd: str, cwd: Path, env: dict, where: str) -> None:
    proc = subprocess.Popen(cmd, shell=True, cwd=cwd, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    seen, url = [], None
    try:
        deadline = time.monotonic() + 300
        while url is None and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            seen.append(line)
            found = re.findall(r"http://127\.0\.0\.1:\d+/\S*", line)
            url = found[-1] if found else None  # the banner's last address: the dashboard's
        assert url, f"{where}: {cmd!r} printed no address:\n{''.join(seen)}"
        for _ in range(100):
            try:
                with urllib.request.urlopen(url, timeout=5) as r:
                    assert r.status == 200
                    break
            except OSError:
                time.sleep(0.2)
        else:
            pytest.fail(f"{where}: {url} did not answer")
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            pytest.fail(f"{where}: {cmd!r} did not stop on Ctrl-C")


def _pages_with_code():
    return [p for p in PAGES if any(i == "sh" or i == "python run" for i, _, _ in blocks(p))]


@pytest.mark.parametrize("page", _pages_with_code(), ids=lambda p: p.name)
def test_every_command_in_the_page_runs(page, tmp_path):
    env = {**os.environ, "PATH": f"{BIN}{os.pathsep}{os.environ['PATH']}", "OUT": str(tmp_path / "demo-out"),
           "LIPSYNC_REPO": str(ROOT)}
    env.pop("VIRTUAL_ENV", None)
    for info, body, line in blocks(page):
        where = f"{page.name}:{line}"
        if info == "python run":
            r = subprocess.run([sys.executable, "-c", body], cwd=tmp_path, env=env, capture_output=True,
                               text=True, timeout=300)
            assert r.returncode == 0, f"{where}: python block failed:\n{r.stderr[-3000:]}"
            continue
        if info != "sh":
            continue
        for cmd in commands(body):
            bare = cmd if "\n" in cmd else cmd.split(" #")[0].strip()
            if bare in NOT_RUN_HERE:
                continue
            code = re.search(r"#\s*exits (\d+)\s*$", cmd)
            if re.search(r"#.*Ctrl-C stops", cmd):
                _serve(bare, ROOT if bare.startswith("make ") else tmp_path, env, where)
                continue
            r = subprocess.run(bare, shell=True, cwd=ROOT if bare.startswith("make ") else tmp_path,
                               env=env, capture_output=True, text=True, timeout=600)
            want = int(code.group(1)) if code else 0
            assert r.returncode == want, (f"{where}: {bare!r} exited {r.returncode}, expected {want}:\n"
                                          f"{r.stdout[-2000:]}\n{r.stderr[-3000:]}")
