"""The one ``lipsync`` command: it knows no part, it finds them.

Each part of the kit registers a module in the ``lipsync.commands`` entry-point group
(``pyproject.toml``). The module has ``TITLE`` (its heading in ``lipsync --help``), ``ORDER``
(where the heading goes), ``register(commands)`` (adds its subcommands) and may have
``versions()`` (the engines it runs, for ``lipsync --version``). A new part adds commands by
adding an entry point, without touching this file or the core.

Bad input (:class:`InputError`) exits with code 2 and one line on stderr naming the file or option.
"""

from __future__ import annotations

import argparse
import difflib
import os
import re
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from types import ModuleType

from lipsync_core import __version__
from lipsync_core.cliargs import error_line
from lipsync_core.errors import InputError

GROUP = "lipsync.commands"
DISTRIBUTION = "lipsync-kit"


@dataclass
class Part:
    name: str                      # the entry point's name
    module: ModuleType
    listed: list[tuple[str, str]] = field(default_factory=list)   # (command as typed, help)

    @property
    def title(self) -> str:
        return getattr(self.module, "TITLE", self.name)

    @property
    def order(self) -> int:
        return getattr(self.module, "ORDER", 100)


#: Option names people bring from other tools, and ours for them (the "did you mean" of an
#: unknown option, beside spelling).
SYNONYMS = {"--resolution": "--size", "--res": "--size", "--dimensions": "--size", "--framerate": "--fps",
            "--frame-rate": "--fps", "--rate": "--fps", "--out": "--output", "--input": "--audio",
            "--wav": "--audio", "--model": "--method", "--algorithm": "--method", "--avatar": "--character"}


def _worth_saying(action: argparse.Action) -> bool:
    return (action.default not in (None, False, argparse.SUPPRESS) and action.nargs != 0
            and bool(action.option_strings) and "default" not in (action.help or "").lower())


class HelpFormatter(argparse.HelpFormatter):
    """argparse's, with each option's default said where it has one worth saying."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        return f"{text} (default: %(default)s)" if _worth_saying(action) and text.strip() else text


def _close(word: str, choices) -> str:
    choices = list(choices)
    if SYNONYMS.get(word) in choices:
        return f"; did you mean {SYNONYMS[word]}?"
    found = difflib.get_close_matches(word, choices, n=1, cutoff=0.6)
    return f"; did you mean {found[0]}?" if found else ""


class Parser(argparse.ArgumentParser):
    """The kit's parsers: usage lines name the command as typed, unknown options and commands
    get a "did you mean", and the internal names of multi-word commands stay out of sight."""

    hidden: set[str] = set()  # internal names of multi-word commands (`character-inspect`)
    spelled: dict[str, str] = {}  # ... and how each is typed

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def add_argument(self, *args, **kwargs):
        action = super().add_argument(*args, **kwargs)
        if not action.help and _worth_saying(action):  # argparse shows nothing for no help at all
            action.help = "default: %(default)s"
        return action

    def parse_known_args(self, args=None, namespace=None):
        ns, extras = super().parse_known_args(args, namespace)
        if not hasattr(ns, "_leaf"):  # the innermost parser that ran finishes first
            ns._leaf = self
        return ns, extras

    def parse_args(self, args=None, namespace=None):
        ns, extras = self.parse_known_args(args, namespace)
        if extras:
            leaf = ns._leaf
            options = [o for a in leaf._actions for o in a.option_strings]
            hint = next((_close(x.split("=")[0], options) for x in extras if x.startswith("-")), "")
            leaf.error(f"unrecognized arguments: {' '.join(extras)}{hint}")
        del ns._leaf
        return ns

    def error(self, message: str):
        m = re.match(r"argument (\S+): invalid choice: '([^']*)' \(choose from (.*)\)$", message)
        if m:
            choices = [c.strip(" '") for c in m.group(3).split(",")]
            shown = [c for c in choices if c not in self.hidden]
            typed = shown + [self.spelled[c] for c in choices if c in self.hidden]
            what = "command" if m.group(1) == "COMMAND" else f"{self.prog.removeprefix('lipsync ')} command"
            message = (f"unknown {what} {m.group(2)!r}{_close(m.group(2), typed)} (one of: "
                       f"{', '.join(shown)}; lipsync --help lists them all)")
        super().error(message)


class Commands:
    """What a part's ``register`` receives: it adds subcommands under the part's heading."""

    def __init__(self, sub: argparse._SubParsersAction, aliases: dict[tuple[str, ...], str]):
        self._sub = sub
        self._aliases = aliases
        self.part: Part | None = None

    def add(self, name: str, help: str, run: Callable[[argparse.Namespace], int] | None = None,
            **kwargs) -> argparse.ArgumentParser:
        """A subcommand ``lipsync NAME``; ``run(args)`` returns the exit code. A command with
        subcommands of its own passes no ``run`` and adds them to the parser it gets back."""
        if name in self._sub.choices:
            raise RuntimeError(f"command {name!r} is registered twice")
        p = self._sub.add_parser(name, help=help, description=kwargs.pop("description", help),
                                 prog=f"lipsync {name}", **kwargs)
        if run is not None:
            p.set_defaults(func=run)
        p.set_defaults(command=name)
        self.part.listed.append((name, help))
        return p

    def add_verb(self, words: tuple[str, ...], help: str,
                 run: Callable[[argparse.Namespace], int]) -> argparse.ArgumentParser:
        """``lipsync WORD WORD ...`` for a command whose first word also takes a positional
        argument (``lipsync analyze EXPORT`` beside ``lipsync analyze simulate``)."""
        hidden = "-".join(words)
        p = self._sub.add_parser(hidden, prog=f"lipsync {' '.join(words)}", description=help)
        Parser.hidden.add(hidden)
        Parser.spelled[hidden] = " ".join(words)
        p.set_defaults(func=run, command=" ".join(words))
        self._aliases[words] = hidden
        self.part.listed.append((" ".join(words), help))
        return p


def discover() -> list[ModuleType]:
    """The parts' command modules, from the installed entry points (none when the kit runs from
    a source tree that was never installed)."""
    from importlib import metadata  # ~60 ms to import: only when another part is asked for

    eps = sorted(metadata.entry_points(group=GROUP), key=lambda e: e.name)
    return [ep.load() for ep in eps]


def _listing(parts: list[Part]) -> str:
    rows = []
    for part in parts:
        rows.append((part.title, None))
        rows += part.listed
    width = max(len(name) for name, h in rows if h is not None) + 2
    out = ["commands (lipsync COMMAND --help for each):"]
    for name, h in rows:
        out.append(f"\n{name}" if h is None else f"  {name:<{width}}{h}")
    return "\n".join(out)


def _sub_listing(parser: argparse.ArgumentParser) -> list[tuple[str, str]]:
    """A command's own subcommands (``stimuli build``), for the grouped listing."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return [(a.dest, a.help or "") for a in action._choices_actions]
    return []


def versions(modules: list[ModuleType]) -> str:
    """The kit's version and those of the engines each part runs (None: not found here)."""
    import platform

    lines = [f"lipsync {__version__} (python {platform.python_version()})"]
    for m in modules:
        if hasattr(m, "versions"):
            for name, v in m.versions().items():
                lines.append(f"  {name:12} {v if v else 'not found'}")
    return "\n".join(lines)


class _VersionAction(argparse.Action):
    def __init__(self, option_strings, modules, dest=argparse.SUPPRESS, **kwargs):
        super().__init__(option_strings, nargs=0, dest=dest, default=argparse.SUPPRESS, **kwargs)
        self.modules = modules

    def __call__(self, parser, namespace, values, option_string=None):
        print(versions(self.modules))
        parser.exit()


def build_parser(modules: list[ModuleType] | None = None
                 ) -> tuple[argparse.ArgumentParser, dict[tuple[str, ...], str]]:
    """The whole parser and the multi-word aliases, from the parts' modules."""
    modules = discover() if modules is None else modules
    ap = Parser(prog="lipsync", usage="%(prog)s [-h] [--version] COMMAND ...",
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 description="Constraint-based lip-sync for games and VR: tags -> clip "
                                             "-> exports -> stimuli -> study -> analysis.")
    ap.add_argument("--version", action=_VersionAction, modules=modules,
                    help="the kit's version and its engines' (pocketsphinx, espeak-ng, three, Chromium)")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND", required=True, help=argparse.SUPPRESS)
    aliases: dict[tuple[str, ...], str] = {}
    commands = Commands(sub, aliases)
    parts = []
    for m in sorted(modules, key=lambda m: getattr(m, "ORDER", 100)):
        part = Part(m.__name__.split(".")[0], m)
        commands.part = part
        m.register(commands)
        rows = []  # a command with subcommands of its own lists each of them
        for name, h in part.listed:
            nested = _sub_listing(sub.choices[name]) if name in sub.choices else []
            rows += [(f"{name} {s}", sh) for s, sh in nested] or [(name, h)]
        part.listed = rows
        parts.append(part)
    ap.epilog = _listing(parts)  # grouped by part (argparse's own one-block listing is suppressed)
    _describe(sub)
    for words, hidden in aliases.items():  # `lipsync character --help` names `character inspect`
        first = sub.choices.get(words[0])
        if first is not None:
            first.formatter_class = argparse.RawDescriptionHelpFormatter
            verb = sub.choices[hidden]
            first.epilog = (first.epilog + "\n" if first.epilog else "more commands:\n") + \
                f"  lipsync {' '.join(words):<26} {verb.description}"
    return ap, aliases


def _describe(sub: argparse._SubParsersAction) -> None:
    """Every (sub)command's help page opens with its one line, as its listing gives it."""
    helps = {a.dest: a.help for a in sub._choices_actions}
    for name, parser in sub.choices.items():
        if parser.description is None and helps.get(name):
            parser.description = helps[name]
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                _describe(action)


def _expand(argv: list[str], aliases: dict[tuple[str, ...], str]) -> list[str]:
    for words, hidden in aliases.items():
        if tuple(argv[:len(words)]) == words:
            return [hidden, *argv[len(words):]]
    return argv


def main(argv: list[str] | None = None, modules: list[ModuleType] | None = None) -> int:
    """Run ``lipsync ARGV`` with the commands of ``modules`` (None: every installed part's)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser, aliases = build_parser(modules)
    args = parser.parse_args(_expand(argv, aliases))
    try:
        return args.func(args)
    except InputError as e:
        print(error_line(args.command, str(e)), file=sys.stderr)
        return 2
    except BrokenPipeError:  # `lipsync visemes | head`: the reader left; that is not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
