"""Errors a user can fix: each carries where (file, key) and what is allowed.

The CLI turns these into one line on stderr and exit code 2. Imports nothing of the package.
"""


class UserError(Exception):
    """Bad input: rendered as one line, exit code 2, never a traceback."""

    def __init__(self, message: str, *, file: str | None = None, key: str | None = None):
        self.message = message
        self.file = file
        self.key = key
        super().__init__(self.line())

    def line(self) -> str:
        where = []
        if self.file:
            where.append(str(self.file))
        if self.key:
            where.append(f"key '{self.key}'")
        prefix = ": ".join(where)
        text = f"{prefix}: {self.message}" if prefix else self.message
        return " ".join(text.split())  # always one line


class ConfigError(UserError):
    """A run or sweep configuration is malformed, unknown or out of range."""


class ScenarioError(UserError):
    """A scenario file or its road data cannot be used."""
