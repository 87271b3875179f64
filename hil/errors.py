"""The project's exceptions: one base class, a few specific ones under it.

The CLI turns any ``CraneHilError`` into one ``error: ...`` line and exit code 2 (config) or 1
(everything else); the traceback is shown only with ``--debug``.
"""


class CraneHilError(Exception):
    """Base class of every error this project raises on purpose."""


class ConfigError(CraneHilError):
    """A configuration file is invalid; ``problems`` lists every violation found."""

    def __init__(self, source: str, problems: list[str]):
        self.source = source
        self.problems = list(problems)
        lines = "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(f"{source}: {len(self.problems)} problem(s):\n{lines}")


class FmuBuildError(CraneHilError):
    """The plant FMU could not be built from its C sources."""


class FmuError(CraneHilError):
    """An FMI call on the plant FMU failed."""
