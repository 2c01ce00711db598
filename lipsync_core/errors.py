"""The one exception type for bad input: it names the file, the place in it and what was expected."""

from __future__ import annotations


class InputError(ValueError):
    """Bad user input (a file, a field, an option).

    ``source`` is the file (or option) name, ``where`` the entry inside it (a line, a JSON path,
    a TOML key), ``message`` what was wrong and what was expected. ``str()`` gives one line.
    """

    def __init__(self, message: str, source: str | None = None, where: str | None = None):
        self.message = message
        self.source = source
        self.where = where
        super().__init__(self.__str__())

    def __str__(self) -> str:
        prefix = ": ".join(p for p in (self.source, self.where) if p)
        return f"{prefix}: {self.message}" if prefix else self.message
