"""Every project exception is one ``error:`` line from the CLI; library internals fail loudly."""

import inspect
import socket

import pytest

import hil.errors as errors
from hil import cli


def _project_errors():
    return [c for _, c in inspect.getmembers(errors, inspect.isclass)
            if issubclass(c, errors.CraneHilError)]


def test_errors_live_in_one_module_under_one_base():
    import importlib
    import pkgutil

    import hil

    outside = []
    for info in pkgutil.walk_packages(hil.__path__, "hil."):
        module = importlib.import_module(info.name)
        for name, obj in inspect.getmembers(module, inspect.isclass):
            if issubclass(obj, Exception) and obj.__module__ == info.name \
                    and info.name != "hil.errors":
                outside.append(f"{info.name}.{name}")
    assert not outside, outside
    assert len(_project_errors()) >= 10


@pytest.mark.parametrize("exc_class", _project_errors(), ids=lambda c: c.__name__)
def test_cli_prints_one_line_for_every_project_error(exc_class, monkeypatch, capsys):
    if exc_class is errors.ConfigError:
        exc = exc_class("some.yaml", ["a (=1) must be > 2"])
    elif exc_class is errors.StopRun:
        exc = exc_class("failed", "it went wrong")
    else:
        exc = exc_class("it went wrong")

    def boom(args):
        raise exc

    monkeypatch.setattr(cli.fmu, "run", boom)
    code = cli.main(["fmu", "build"])
    err = capsys.readouterr().err
    assert code == (2 if issubclass(exc_class, errors.ConfigError) else 1)
    assert err.startswith("error: ") and "Traceback" not in err
    if exc_class is not errors.ConfigError:  # a config error lists its problems below
        assert err.count("\n") == 1


def test_python_can_internal_missing_names_python_can_and_its_version():
    import can

    from hil.bus.transport import _receive_socket

    class MovedInternals:
        pass

    with pytest.raises(errors.LibraryError, match=f"python-can {can.__version__}.*_socket"):
        _receive_socket(MovedInternals(), "udp_multicast")
    with pytest.raises(errors.LibraryError, match="SocketcanBus.socket"):
        _receive_socket(MovedInternals(), "socketcan")
    assert _receive_socket(MovedInternals(), "virtual") is None

    class Udp:  # what python-can 4.6.1 has
        class _multicast:
            _socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    try:
        assert _receive_socket(Udp(), "udp_multicast") is Udp._multicast._socket
    finally:
        Udp._multicast._socket.close()


def test_a_single_config_problem_is_one_line_several_are_a_list():
    one = errors.ConfigError("s.yaml", ["run.duration_s (=-1) must be > 0"])
    assert str(one) == "s.yaml: run.duration_s (=-1) must be > 0"
    two = errors.ConfigError("s.yaml", ["a (=1) must be > 2", "b: unknown key"])
    assert str(two) == "s.yaml: 2 problem(s):\n  - a (=1) must be > 2\n  - b: unknown key"
