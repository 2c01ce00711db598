"""The house: the ground floor imports nothing above it, and each part owns its commands."""

from __future__ import annotations

import ast
import json
import os
import pty
import re
import shutil
import subprocess
import sys
import types
from importlib import metadata
from pathlib import Path

import pytest

from conftest import EXAMPLE, ROOT
from lipsync_core import cli as core_cli
from lipsync_core.command import GROUP, build_parser, main, versions

LIPSYNC = Path(sys.executable).with_name("lipsync")
PARTS = ("lipsync_core", "stimuli", "study_app", "analysis")
# who may not import whom: the core is the ground floor; analysis reads the study's export,
# never the stimuli
FORBIDDEN = {"lipsync_core": {"stimuli", "study_app", "analysis"}, "analysis": {"stimuli"}}


def imported_packages(source: str) -> set[str]:
    """Top-level packages a module's source imports: import statements anywhere (also inside
    functions) and ``importlib.import_module("...")`` / ``__import__("...")`` with a literal."""
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module.split(".")[0])
        elif (isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant)
              and isinstance(node.args[0].value, str)
              and ((isinstance(node.func, ast.Attribute) and node.func.attr == "import_module")
                   or (isinstance(node.func, ast.Name) and node.func.id == "__import__"))):
            found.add(node.args[0].value.split(".")[0])
    return found


def test_the_checker_sees_every_kind_of_import():
    src = ("import os\nimport stimuli.video as v\ndef f():\n    from study_app import store\n"
           "    import importlib\n    importlib.import_module('analysis.run')\n    __import__('x.y')\n"
           "from . import sibling\n")
    assert imported_packages(src) == {"os", "stimuli", "study_app", "importlib", "analysis", "x"}


@pytest.mark.parametrize("part", sorted(FORBIDDEN))
def test_no_part_imports_a_floor_above_it(part):
    offences = []
    for path in sorted((ROOT / part).rglob("*.py")):
        bad = imported_packages(path.read_text(encoding="utf-8")) & FORBIDDEN[part]
        offences += [f"{path.relative_to(ROOT)} imports {b}" for b in sorted(bad)]
    assert not offences, offences


def test_importing_all_of_the_core_loads_no_other_part():
    code = ("import pkgutil, importlib, sys, lipsync_core\n"
            "for m in pkgutil.walk_packages(lipsync_core.__path__, 'lipsync_core.'):\n"
            "    importlib.import_module(m.name)\n"
            "print(sorted({n.split('.')[0] for n in sys.modules} & {'stimuli', 'study_app', 'analysis'}))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


def test_every_package_says_what_it_is():
    for part in PARTS:
        doc = __import__(part).__doc__ or ""
        assert "placeholder" not in doc and len(doc.split()) >= 12, (part, doc)
        assert len(doc.strip().splitlines()) <= 4, part


def test_each_part_registers_its_commands_through_an_entry_point():
    eps = {ep.name: ep.value for ep in metadata.entry_points(group=GROUP)}
    assert eps == {"core": "lipsync_core.cli", "stimuli": "stimuli.cli", "study": "study_app.cli",
                   "analysis": "analysis.cli"}
    for value in eps.values():
        module = __import__(value, fromlist=["register"])
        assert callable(module.register) and module.TITLE


def _commands_of(module) -> set[str]:
    parser, _ = build_parser([module])
    sub = next(a for a in parser._actions if a.dest == "command")
    return set(sub.choices)


def test_the_core_knows_only_its_own_commands():
    assert _commands_of(core_cli) == {"animate", "metrics", "plot", "visemes", "say", "align",
                                      "import", "demo"}
    # the dispatcher's shortcut: a core command runs without the other parts being looked up
    assert set(core_cli.COMMANDS) == _commands_of(core_cli)


def test_a_core_command_starts_without_the_other_parts():
    """`lipsync align ...` builds only the core's parser (no entry-point search: importing
    importlib.metadata and scanning every installed package cost ~0.1 s of a one-line
    command); any other command, or none, gets every part's."""
    from lipsync_core.entry import modules_for

    assert modules_for(["align", "x.wav"]) == [core_cli]
    everything = modules_for([])
    assert len(everything) == 4 and modules_for(["stimuli", "build"]) == everything
    assert modules_for(["--help"]) == everything
    code = ("import sys; from lipsync_core.entry import main\n"
            "try:\n    main(['visemes', '--help'])\nexcept SystemExit:\n    pass\n"
            "print('importlib.metadata' in sys.modules, 'stimuli' in sys.modules)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split()[-2:] == ["False", "False"], r.stdout


def test_help_lists_every_command_under_its_part():
    r = subprocess.run([LIPSYNC, "--help"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    text = r.stdout
    modules = sorted((ep.load() for ep in metadata.entry_points(group=GROUP)), key=lambda m: m.ORDER)
    starts = [text.index(m.TITLE) for m in modules]
    assert starts == sorted(starts)  # parts in pipeline order
    for m, start, end in zip(modules, starts, [*starts[1:], len(text)], strict=True):
        parser, _ = build_parser([m])
        listed = [line.strip().split("  ")[0] for line in parser.epilog.splitlines()
                  if line.startswith("  ")]
        assert listed, m.TITLE
        for name in listed:  # under its own part's heading, not another's
            assert start < text.index(f"\n  {name} ") < end, name
    for name in ("animate", "stimuli build", "stimuli check", "study serve", "study export", "edit",
                 "analyze simulate", "render", "export", "character"):
        assert f"\n  {name} " in text, name


def test_version_names_the_engines():
    if not (ROOT / "study_app" / "web" / "dist" / "versions.json").exists():
        pytest.fail("the client is not built, so its three.js version is unknown: run `make` "
                    "(npm run build)")
    r = subprocess.run([LIPSYNC, "--version"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    lines = dict(line.split(None, 1) for line in r.stdout.splitlines()[1:])
    assert r.stdout.startswith("lipsync 0.1.0")
    assert lines["pocketsphinx"] == metadata.version("pocketsphinx")
    assert lines["espeak-ng"].startswith("1.5")
    pinned = json.loads((ROOT / "package.json").read_text())["devDependencies"]["three"]
    assert lines["three"] == pinned
    if shutil.which("festival"):
        assert lines["festival"][0].isdigit()
    if Path("/usr/bin/chromium").exists():
        assert lines["chromium"][0].isdigit() and "/usr/bin/chromium" in lines["chromium"]


def test_a_new_part_adds_commands_without_touching_the_core(capsys):
    calls = []
    part = types.ModuleType("newpart.cli")
    part.TITLE, part.ORDER = "newpart: a part nobody had", 50
    part.versions = lambda: {"newengine": "9.9"}

    def register(commands):
        p = commands.add("hello", "say hello", lambda a: calls.append(a.name) or 0)
        p.add_argument("name")
        commands.add_verb(("hello", "twice"), "say it twice", lambda a: calls.append("twice") or 3)

    part.register = register
    parser, aliases = build_parser([core_cli, part])
    assert "newpart: a part nobody had\n  hello " in parser.epilog
    assert "hello twice" in parser.epilog
    assert parser.epilog.index("core (lipsync_core)") < parser.epilog.index("newpart")
    args = parser.parse_args(["hello", "world"])
    assert args.func(args) == 0 and calls == ["world"]
    assert "newengine    9.9" in versions([part])

    dup = types.ModuleType("dup.cli")
    dup.register = lambda commands: commands.add("animate", "again", lambda a: 0)
    with pytest.raises(RuntimeError, match="registered twice"):
        build_parser([core_cli, dup])


def test_bad_input_exits_2_with_one_line(tmp_path, capsys):
    assert main(["animate", str(tmp_path / "missing.json"), "-o", str(tmp_path / "c.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("lipsync animate: error:") and "missing.json" in err and "\n" not in err
    assert main(["analyze", "simulate", "-n", "1", "-o", str(tmp_path / "sim")]) == 2
    assert capsys.readouterr().err.startswith("lipsync analyze simulate: error: -n:")


def _run_in_terminal(args, cwd) -> tuple[int, str]:
    """Run ``lipsync ARGS`` with stderr on a pseudo-terminal: what a person at a terminal sees."""
    master, slave = pty.openpty()
    env = {**os.environ, "COLUMNS": "120", "TERM": "xterm"}
    proc = subprocess.Popen([LIPSYNC, *args], cwd=cwd, stdout=subprocess.DEVNULL, stderr=slave,
                            env=env)
    os.close(slave)
    out = b""
    while True:
        try:
            chunk = os.read(master, 4096)
        except OSError:
            break
        if not chunk:
            break
        out += chunk
    os.close(master)
    return proc.wait(timeout=300), out.decode("utf-8", "replace")


def test_render_progress_shows_rate_and_eta_on_a_terminal_and_nothing_in_a_pipe(tmp_path):
    wav = tmp_path / "a.wav"
    subprocess.run([LIPSYNC, "say", "Nice job", "-o", wav], check=True, timeout=60)
    subprocess.run([LIPSYNC, "animate", EXAMPLE, "-o", tmp_path / "c.json", "-q"], check=True, timeout=60)
    args = ["render", "c.json", "--audio", "a.wav", "--size", "160x120", "--fps", "10"]
    rc, seen = _run_in_terminal([*args, "-o", "t.mp4"], tmp_path)
    assert rc == 0, seen
    assert "render t.mp4" in seen and "eta" in seen and "100%" in seen
    r = subprocess.run([LIPSYNC, *args, "-o", "p.mp4"], cwd=tmp_path, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    assert re.fullmatch(r"p\.mp4: \d+ frames at 10 fps", r.stderr.strip()), r.stderr  # no bar in a log


# --- the import graph between files ------------------------------------------------------------

PACKAGES = PARTS
SCRIPT_FOLDERS = ("benchmarks", "tests")  # run with their own folder on sys.path: modules by name
LAZY = re.compile(r"#\s*(off start-up: \d+(\.\d+)? ms|lazy: \S)")


def project_modules(root: Path = ROOT) -> dict[str, Path]:
    """Every project module by its import name: the parts' packages, and the benchmarks' and the
    tests' scripts by their file names (each folder runs with itself on sys.path)."""
    found = {}
    for part in PACKAGES:
        for p in sorted((root / part).rglob("*.py")):
            parts = list(p.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            found[".".join(parts)] = p
    for folder in SCRIPT_FOLDERS:
        for p in sorted((root / folder).glob("*.py")):
            found.setdefault(p.stem, p)
    return found


def import_edges(modules: dict[str, Path]) -> dict[str, dict[str, list[tuple[int, bool]]]]:
    """module -> the project modules it imports, each with (line, inside a function) per import
    statement: module-level and function-level imports alike, relative ones resolved."""
    edges: dict[str, dict[str, list[tuple[int, bool]]]] = {}
    for name, path in modules.items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        out: dict[str, list[tuple[int, bool]]] = {}

        def visit(node, in_function: bool, out=out, package=package, name=name):
            for child in ast.iter_child_nodes(node):
                inside = in_function or isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef)
                targets = []
                if isinstance(child, ast.Import):
                    targets = [a.name for a in child.names]
                elif isinstance(child, ast.ImportFrom):
                    base = child.module or ""
                    if child.level:
                        up = package.split(".")[:len(package.split(".")) - (child.level - 1)]
                        base = ".".join(up + ([child.module] if child.module else []))
                    targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base
                               for a in child.names]
                for t in targets:
                    while t and t not in modules:
                        t = t.rpartition(".")[0]
                    if t and t != name:
                        out.setdefault(t, []).append((child.lineno, in_function))
                visit(child, inside)

        visit(tree, False)
        edges[name] = out
    return edges


def import_loops(edges: dict[str, dict]) -> list[list[str]]:
    """The strongly connected groups of more than one module (Tarjan's algorithm, iterative)."""
    index, low, on, stack, loops, counter = {}, {}, set(), [], [], [0]
    for start in edges:
        if start in index:
            continue
        work = [(start, iter(edges[start]))]
        index[start] = low[start] = counter[0]
        counter[0] += 1
        stack.append(start)
        on.add(start)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter[0]
                    counter[0] += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(edges.get(w, {}))))
                    break
                if w in on:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    group = []
                    while True:
                        w = stack.pop()
                        on.discard(w)
                        group.append(w)
                        if w == v:
                            break
                    if len(group) > 1:
                        loops.append(sorted(group))
    return loops


def test_no_import_loop_between_files():
    loops = import_loops(import_edges(project_modules()))
    assert not loops, "files that import each other (at module or function level): " + "; ".join(
        " <-> ".join(group) for group in loops)


def test_the_loop_finder_sees_a_loop_hidden_in_a_function(tmp_path):
    pkg = tmp_path / "lipsync_core"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from lipsync_core.b import f\n")
    (pkg / "b.py").write_text("def f():\n    from . import a\n    return a\n")
    (pkg / "c.py").write_text("import lipsync_core.a\n")
    for part in PACKAGES[1:]:
        (tmp_path / part).mkdir()
    modules = project_modules(tmp_path)
    edges = import_edges(modules)
    assert edges["lipsync_core.b"] == {"lipsync_core.a": [(2, True)]}
    assert import_loops(edges) == [["lipsync_core.a", "lipsync_core.b"]]


def test_a_function_level_import_names_its_measured_cost():
    """Imports sit at the top of their module; one of a project module inside a function says
    why on its line or just above its group of imports: ``# off start-up: N ms`` (what importing
    it there would add to its module's import, measured) or ``# lazy: REASON``."""
    modules = project_modules()
    offences = []
    for name, targets in import_edges(modules).items():
        path = modules[name]
        if path.parent.name == "tests":
            continue  # a test imports what it tests where it tests it
        lines = path.read_text(encoding="utf-8").splitlines()
        for line_no in sorted({n for uses in targets.values() for n, inside in uses if inside}):
            i = line_no - 1
            while i >= 0 and not LAZY.search(lines[i]):
                above = lines[i - 1].strip() if i else ""
                if not (above.startswith(("from ", "import ")) or above.endswith((",", "(")) or LAZY.search(above)):
                    i = -1
                    break
                i -= 1
            if i < 0:
                offences.append(f"{path.relative_to(ROOT)}:{line_no}")
    assert not offences, offences


# --- the map (docs/architecture.md) ------------------------------------------------------------

ARCHITECTURE = ROOT / "docs" / "architecture.md"
SUFFIXES = (".py", ".toml", ".js", ".mjs", ".md", ".html")


def _map_paragraphs() -> dict[str, list[str]]:
    """The map's paragraphs by the folder they open with (``**`folder/`**``): the names each
    lists in backticks."""
    text = ARCHITECTURE.read_text(encoding="utf-8")
    section = text[text.index("## The map"):text.index("## Conventions")]
    out: dict[str, list[str]] = {}
    for para in section.split("\n\n"):
        for m in re.finditer(r"\*\*`([\w/]+/)`\*\*", para):
            names = re.findall(r"`([^`\s]+)`", para[m.end():].split("**`")[0])
            out[m.group(1)] = names
    return out


def test_every_path_the_architecture_page_names_exists():
    text = ARCHITECTURE.read_text(encoding="utf-8")
    missing = []
    for token in set(re.findall(r"`([\w./-]+)`", text)):
        rooted = "/" in token and token.split("/")[0] in (*PARTS, "benchmarks", "tests", "docs")
        if rooted and not (ROOT / token.rstrip("/")).exists():
            missing.append(token)
    for folder, names in _map_paragraphs().items():
        for name in names:
            plain = name.endswith(SUFFIXES + ("/",)) and "/" not in name.rstrip("/")
            if plain and not any((ROOT / folder).rglob(name.rstrip("/"))):
                missing.append(f"{folder}{name}")
    assert not missing, missing


def test_the_map_names_every_package_folder_and_module():
    paragraphs = _map_paragraphs()
    folders = {p.parent.relative_to(ROOT).as_posix() + "/" for part in PARTS
               for p in (ROOT / part).rglob("__init__.py")}
    assert folders - set(paragraphs) == set(), "package folders missing from the map"
    unnamed = [f"{folder}{p.name}" for folder in folders for p in sorted((ROOT / folder).glob("*.py"))
               if p.name != "__init__.py" and p.name not in paragraphs[folder]]
    assert not unnamed, unnamed
    web = ROOT / "study_app" / "web"
    listed = " ".join(paragraphs["study_app/web/"])
    for sub in ("client", "editor", "shared"):
        assert f"{sub}/" in listed, sub
    for p in sorted((web / "shared").glob("*.js")):
        assert p.name in listed, p.name
