"""The five constraint kinds of the paper: absolute, min, max, range and relative.

A constraint restricts one articulator parameter at the onset of a viseme. Values are
fractions of full travel; ``relative`` is a change from the parameter's current value.
"""

from __future__ import annotations

from dataclasses import dataclass

KINDS = ("absolute", "min", "max", "range", "relative")
#: The kinds checked against the curve and keyed only where broken.
BOUND_KINDS = frozenset(("min", "max", "range"))

#: Tolerance (fractions of full travel) within which a bound counts as met.
TOLERANCE = 1e-9


@dataclass(frozen=True, slots=True)
class Constraint:
    """One constraint. ``lo``/``hi`` are the admissible interval (equal for ``absolute``, one side
    open for ``min``/``max``); for ``relative`` ``lo == hi`` is the change ``d``."""

    kind: str
    lo: float
    hi: float

    @staticmethod
    def absolute(x: float) -> Constraint:
        return Constraint("absolute", x, x)

    @staticmethod
    def minimum(x: float) -> Constraint:
        return Constraint("min", x, float("inf"))

    @staticmethod
    def maximum(x: float) -> Constraint:
        return Constraint("max", float("-inf"), x)

    @staticmethod
    def between(lo: float, hi: float) -> Constraint:
        return Constraint("range", lo, hi)

    @staticmethod
    def relative(d: float) -> Constraint:
        return Constraint("relative", d, d)

    @property
    def is_bound(self) -> bool:
        """True for min, max and range: constraints checked against the curve, keyed only if broken."""
        return self.kind in BOUND_KINDS

    def violation(self, value: float) -> float:
        """How far ``value`` lies outside the admissible interval (0 when met). Not for relative."""
        if value < self.lo:
            return self.lo - value
        if value > self.hi:
            return value - self.hi
        return 0.0

    def project(self, value: float) -> float:
        """The nearest admissible value: ``value`` itself when met, else the broken bound."""
        return min(max(value, self.lo), self.hi)

    def pose_value(self, previous: float) -> float:
        """The single value a full-pose method uses: absolute -> x, min/max -> the bound,
        range -> midpoint, relative -> previous + d."""
        if self.kind == "absolute":
            return self.lo
        if self.kind == "min":
            return self.lo
        if self.kind == "max":
            return self.hi
        if self.kind == "range":
            return 0.5 * (self.lo + self.hi)
        return previous + self.lo

