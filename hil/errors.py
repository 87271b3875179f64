"""The project's exceptions: one base class, a few specific ones under it.

The CLI turns any ``CraneHilError`` into one ``error: ...`` line and exit code 2 (config) or 1
(everything else); the traceback is shown only with ``--debug``. Library errors (fmpy,
python-can, rerun, OS errors) are wrapped in one of these with ``raise ... from``.
"""


class CraneHilError(Exception):
    """Base class of every error this project raises on purpose."""


class ConfigError(CraneHilError):
    """A configuration file is invalid; ``problems`` lists every violation found.

    One problem reads as one line (``source: problem``), several as a list below the source.
    """

    def __init__(self, source: str, problems: list[str]):
        self.source = source
        self.problems = list(problems)
        if len(self.problems) == 1:
            super().__init__(f"{source}: {self.problems[0]}")
            return
        lines = "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(f"{source}: {len(self.problems)} problem(s):\n{lines}")


class ConfigWarning(UserWarning):
    """A configuration file is valid but probably not what was meant (it is empty): the CLI
    prints it as one ``warning: ...`` line and runs on."""


class BusLoadError(ConfigError):
    """The bus's bitrate cannot carry one control cycle's frames in the period: a bad
    configuration (exit code 2, nothing is run), told in one line."""

    def __init__(self, text: str):
        CraneHilError.__init__(self, text)
        self.source = "bus"
        self.problems = [text]


class FmuBuildError(CraneHilError):
    """The plant FMU could not be built from its C sources."""


class FmuError(CraneHilError):
    """An FMI call on the plant FMU failed."""


class FrameError(CraneHilError):
    """A CAN frame could not be encoded or decoded, or a DBC cannot be compiled into a codec.

    ``message_name`` and ``signal_name`` name the frame and the signal when known, ``value`` is
    the offending value and ``allowed`` the allowed range or length as text.
    """

    def __init__(self, text: str, *, message_name: str | None = None,
                 signal_name: str | None = None, value: object = None,
                 allowed: str | None = None):
        super().__init__(text)
        self.message_name = message_name
        self.signal_name = signal_name
        self.value = value
        self.allowed = allowed


class BusError(CraneHilError):
    """A CAN bus could not be opened or used."""


class NetnsError(CraneHilError):
    """A private network namespace could not be created."""


class LibraryError(CraneHilError):
    """A library no longer has an internal the bench depends on (see ``internal``)."""


class NodeError(CraneHilError):
    """A node (the drive or the controller) could not bring up or run its peer."""


class RecordingError(CraneHilError):
    """A Rerun recording could not be written, merged, read or shown."""


class RunDirError(CraneHilError):
    """A run directory is missing, incomplete or unreadable; or, before a run, not a
    directory, not writable, short of space or in use by another run."""


class DiskSpaceError(CraneHilError):
    """The disk cannot hold a run's data: the space could not be reserved before the run, or
    the disk filled while it ran (what was measured until then stays readable)."""


class RunError(CraneHilError):
    """A process of the bench failed during a run."""


class StartInterrupted(CraneHilError):
    """A stop (Ctrl-C, SIGTERM) came while a run was starting: nothing more is started."""


class StopRun(CraneHilError):
    """The controller ends its cycles: ``outcome`` (``hil.control.supervisor.OUTCOMES``) and
    ``reason``; raised inside the node, turned into its report's outcome."""

    def __init__(self, outcome: str, reason: str):
        super().__init__(reason)
        self.outcome = outcome
        self.reason = reason


class MachineError(CraneHilError):
    """The machine's or a process's figures (CPU times, load, memory) could not be read from
    /proc, or were too few to measure anything."""


def internal(library: str, installed_version: str, what: str) -> LibraryError:
    """The error for a missing library internal: names the library, its installed version
    and the internal, so the fix (install the pinned version, or adapt the bench) is obvious."""
    return LibraryError(f"{library} {installed_version} has no {what}, which the bench "
                        "depends on: install the version pinned in pyproject.toml")
