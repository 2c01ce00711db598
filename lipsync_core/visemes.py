"""Load and validate viseme definitions (``data/visemes.toml``) and map phonemes to visemes."""

from __future__ import annotations

import hashlib
import math
import re
import tomllib
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from pathlib import Path

from lipsync_core import rig
from lipsync_core.constraints import Constraint
from lipsync_core.errors import InputError
from lipsync_core.toml_schema import ANY, check_keys

#: The 39 phonemes of the CMU Pronouncing Dictionary (ARPAbet, stress digits removed).
CMU_PHONEMES = tuple(
    "AA AE AH AO AW AY B CH D DH EH ER EY F G HH IH IY JH K L M N NG OW OY P R S SH T TH "
    "UH UW V W Y Z ZH".split()
)

#: The 15 visemes of the industry-standard set (Oculus / Meta OVR LipSync naming).
STANDARD_VISEMES = ("sil", "PP", "FF", "TH", "DD", "kk", "CH", "SS", "nn", "RR",
                    "aa", "E", "ih", "oh", "ou")

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


#: How long a viseme's constraints hold (its ``hold``): over its span, or until the release.
HOLDS = ("span", "release")


@dataclass(frozen=True)
class Viseme:
    """A viseme: the phonemes it covers and its constraints, one per constrained parameter."""

    name: str
    phonemes: tuple[str, ...]
    rationale: str
    constraints: dict[str, Constraint] = field(hash=False)
    #: where in its sound the constraints hold: fractions (start, end) of the tag's interval
    #: (its time to its end, or to the next tag); (0, 0) is the tag's instant alone
    span: tuple[float, float] = (0.0, 0.0)
    #: parameters whose constraints the contact velocity mode keeps whatever the speed limit
    requires: tuple[str, ...] = ()
    #: "span": the constraints hold over ``span``; "release": from the span's start until the
    #: stop's release (the tag's ``release``, else the end of its sound)
    hold: str = "span"


@dataclass(frozen=True)
class VisemeSet:
    """A validated set of visemes with its phoneme table and the SHA-256 of its source file."""

    visemes: dict[str, Viseme] = field(hash=False)
    phoneme_map: dict[str, str] = field(hash=False)
    source: str
    sha256: str

    def __getitem__(self, name: str) -> Viseme:
        return self.visemes[name]

    def __contains__(self, name: object) -> bool:
        return name in self.visemes

    def viseme_for_phoneme(self, phoneme: str) -> str | None:
        """The viseme of an ARPAbet phoneme (case and stress digits ignored), or None."""
        return self.phoneme_map.get(normalize_phoneme(phoneme))


def normalize_phoneme(phoneme: str) -> str:
    """``"ah1"`` -> ``"AH"``: upper case, stress digits removed."""
    return phoneme.strip().upper().rstrip("012")


def _line_of(text: str, viseme: str, key: str | None = None) -> str:
    """Best-effort 'line N' for a viseme's table (and key inside it), for error messages."""
    lines = text.splitlines()
    start = None
    for i, line in enumerate(lines):
        s = line.strip()
        if s in (f"[visemes.{viseme}]", f'[visemes."{viseme}"]'):
            start = i
        elif start is not None and key and re.match(rf"^(constraints\.)?{re.escape(key)}\s*=", s):
            return f"line {i + 1}"
        elif start is not None and s.startswith("[") and i > start:
            break
    return f"line {start + 1}" if start is not None else ""


def _parse_constraint(spec: object, param: str, err) -> Constraint:
    lo_hi = rig.value_range(param)
    if not isinstance(spec, dict) or len(spec) != 1:
        err(f"constraint on {param} must be one of {{ absolute = x }}, {{ min = x }}, {{ max = x }}, "
            f"{{ range = [lo, hi] }}, {{ relative = d }}; got {spec!r}")
    (kind, value), = spec.items()

    def number(x: object, what: str) -> float:
        if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
            err(f"{param}.{kind}: {what} must be a finite number, got {x!r}")
        return float(x)

    def in_range(x: float) -> float:
        if not lo_hi[0] <= x <= lo_hi[1]:
            err(f"{param}.{kind}: {x} is outside the parameter's range [{lo_hi[0]}, {lo_hi[1]}]")
        return x

    if kind == "absolute":
        return Constraint.absolute(in_range(number(value, "value")))
    if kind == "min":
        return Constraint.minimum(in_range(number(value, "value")))
    if kind == "max":
        return Constraint.maximum(in_range(number(value, "value")))
    if kind == "range":
        if not isinstance(value, list) or len(value) != 2:
            err(f"{param}.range must be [lo, hi], got {value!r}")
        lo, hi = (in_range(number(v, "bound")) for v in value)
        if lo > hi:
            err(f"{param}.range [{lo}, {hi}]: lo must not exceed hi")
        return Constraint.between(lo, hi)
    if kind == "relative":
        d = number(value, "change")
        span = lo_hi[1] - lo_hi[0]
        if abs(d) > span:
            err(f"{param}.relative: a change of {d} exceeds the parameter's whole travel {span}")
        return Constraint.relative(d)
    err(f"{param}: unknown constraint kind {kind!r} (expected absolute, min, max, range or relative)")
    raise AssertionError  # err raises


def _parse_span(value: object, err) -> tuple[float, float]:
    """``[a, b]``: fractions of a tag's sound, 0 <= a <= b <= 1."""
    if (not isinstance(value, list) or len(value) != 2
            or not all(isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
                       for x in value)):
        err(f"span must be [start, end], fractions of the sound (e.g. [0.25, 0.75]), got {value!r}")
    a, b = (float(x) for x in value)
    if not (0.0 <= a <= 1.0 and 0.0 <= b <= 1.0):
        err(f"span [{a}, {b}] reaches outside its own sound into a neighbour's: both ends must be "
            f"fractions in [0, 1]")
    if a > b:
        err(f"span [{a}, {b}] contradicts itself: its start is after its end")
    return a, b


def parse_visemes(text: str, source: str = "visemes.toml", require_cmu: bool = True) -> VisemeSet:
    """Parse and validate viseme definitions from TOML text.

    Raises `InputError` naming ``source``, the line and the field on any problem: unknown
    parameters or constraint kinds, values outside a parameter's range, a phoneme mapped twice,
    and (with ``require_cmu``) any of the 39 CMU phonemes left unmapped.
    """
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"invalid TOML: {e}", source) from None
    check_keys(raw, {"format": None, "version": None, "visemes": {ANY: None}}, source, text)
    if raw.get("format") != "lipsync.visemes":
        raise InputError('expected format = "lipsync.visemes"', source, "format")
    if raw.get("version") != 1:
        raise InputError(f"unsupported version {raw.get('version')!r} (expected 1)", source, "version")
    table = raw.get("visemes")
    if not isinstance(table, dict) or not table:
        raise InputError("expected a [visemes.NAME] table for each viseme", source, "visemes")

    visemes: dict[str, Viseme] = {}
    phoneme_map: dict[str, str] = {}
    for name, body in table.items():
        def err(msg: str, key: str | None = None, _name=name) -> None:
            where = " ".join(p for p in (_line_of(text, _name, key), f"visemes.{_name}") if p)
            raise InputError(msg, source, where)

        if not _NAME.match(name):
            err(f"viseme name {name!r} must be an identifier (letters, digits, _)")
        if not isinstance(body, dict):
            err("expected a table with phonemes, rationale and constraints")
        unknown = set(body) - {"phonemes", "rationale", "constraints", "span", "requires", "hold"}
        if unknown:
            err(f"unknown field(s) {sorted(unknown)} (expected phonemes, rationale, constraints, "
                f"span, requires, hold)", sorted(unknown)[0])
        phonemes = body.get("phonemes", [])
        if not isinstance(phonemes, list) or not all(isinstance(p, str) and p for p in phonemes):
            err("phonemes must be a list of ARPAbet symbols", "phonemes")
        rationale = body.get("rationale", "")
        if not isinstance(rationale, str) or not rationale.strip():
            err("rationale must be a one-line string saying why the constraints are what they are",
                "rationale")
        cons_raw = body.get("constraints", {})
        if not isinstance(cons_raw, dict):
            err("constraints must be a table: parameter = { kind = value }", "constraints")
        constraints = {}
        for param, spec in cons_raw.items():
            if param not in rig.PARAMETERS:
                err(f"unknown parameter {param!r} (expected one of {', '.join(rig.PARAMETERS)})", param)
            constraints[param] = _parse_constraint(spec, param, lambda m, _p=param: err(m, _p))
        span = _parse_span(body.get("span", [0.0, 0.0]), lambda m: err(m, "span"))
        requires = body.get("requires", [])
        if not isinstance(requires, list) or not all(isinstance(r, str) for r in requires):
            err("requires must be a list of parameter names", "requires")
        for r in requires:
            c = constraints.get(r)
            if c is None or c.kind == "relative":
                err(f"requires {r!r}, but the viseme has no absolute/min/max/range constraint on it "
                    f"(constrained: {', '.join(constraints) or 'nothing'})", "requires")
        hold = body.get("hold", "span")
        if hold not in HOLDS:
            err(f"hold must be one of {', '.join(repr(h) for h in HOLDS)}, got {hold!r}", "hold")
        for p in phonemes:
            key = normalize_phoneme(p)
            if key in phoneme_map:
                err(f"phoneme {key} is already mapped to viseme {phoneme_map[key]}", "phonemes")
            phoneme_map[key] = name
        visemes[name] = Viseme(name, tuple(normalize_phoneme(p) for p in phonemes),
                               rationale.strip(), constraints, span, tuple(requires), hold)

    if "sil" not in visemes:
        raise InputError("a 'sil' viseme (rest pose) is required", source, "visemes")
    if require_cmu:
        missing = [p for p in CMU_PHONEMES if p not in phoneme_map]
        if missing:
            raise InputError(f"CMU phoneme(s) not mapped to any viseme: {' '.join(missing)}", source,
                             "visemes.*.phonemes")
    sha = hashlib.sha256(text.encode("utf-8")).hexdigest()
    return VisemeSet(visemes, phoneme_map, source, sha)


def load_visemes(path: str | Path | None = None) -> VisemeSet:
    """Load viseme definitions from ``path``, or the bundled default when ``path`` is None."""
    if path is None:
        return default_visemes()
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as e:
        raise InputError(f"cannot read viseme definitions ({e.strerror})", str(path)) from None
    return parse_visemes(text, str(path))


@lru_cache(maxsize=1)
def default_visemes() -> VisemeSet:
    """The bundled ``lipsync_core/data/visemes.toml``."""
    text = resources.files("lipsync_core").joinpath("data/visemes.toml").read_text(encoding="utf-8")
    return parse_visemes(text, "lipsync_core/data/visemes.toml")


@lru_cache(maxsize=1)
def phoneme_classes() -> dict[str, tuple[str, ...]]:
    """The phonetic classes of ``data/phoneme_classes.toml``: class -> ARPAbet phonemes."""
    raw = tomllib.loads(resources.files("lipsync_core").joinpath("data/phoneme_classes.toml")
                        .read_text(encoding="utf-8"))
    return {name: tuple(p) for name, p in raw["classes"].items()}
