"""The Ray session of a sweep, and what reaches the workers through it.

A worker needs only the Python packages (``pip install`` of the bench's dependencies and
ray, the same versions as the driver), not a checkout: the code (``hil/``, ``controller/``
and the ``configs/`` they read, the CANopen network) is staged into a temporary directory and
given to Ray as the job's runtime environment ``working_dir`` (Ray zips it into its object
store and unpacks it on each node), and the FMU's bytes go into the object store once.
``PYTHONPATH`` is emptied for the workers, so a node with a checkout of another version on
its path still runs the driver's code.
"""

from __future__ import annotations

import functools
import shutil
import signal
import tempfile
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from hil.errors import CraneHilError
from hil.paths import CONFIGS, REPO_ROOT

_SHIPPED = ("hil", "controller")
START_ATTEMPTS = 3
_IGNORE = shutil.ignore_patterns("__pycache__", "*.pyc", "sweeps")


def stage_code(dest: Path) -> Path:
    """Copies the packages and the configs a point reads into ``dest``; returns it."""
    for name in _SHIPPED:
        shutil.copytree(REPO_ROOT / name, dest / name, ignore=_IGNORE)
    shutil.copytree(CONFIGS, dest / CONFIGS.name, ignore=_IGNORE)
    return dest


def runtime_env(staged: Path) -> dict:
    return {"working_dir": str(staged), "env_vars": {"PYTHONPATH": ""}}


@dataclass
class Session:
    """A connected Ray: ``cpus`` is what the cluster offers to tasks; ``owned``: this
    session started it (a local Ray) and ends it."""

    address: str
    cpus: int
    nodes: int
    owned: bool


@contextmanager
def ray_session(address: str | None = None, workers: int | None = None) -> Iterator[Session]:
    """Connects to the cluster at ``address`` (``auto``: the one this machine belongs to) or
    starts a local Ray of ``workers`` CPUs (default: this machine's). A Ray already
    initialised in this process (a test's cluster) is used as it is and left running."""
    import ray

    if ray.is_initialized():
        yield _session(ray, owned=False)
        return
    # ray.init installs a SIGTERM handler of its own (``sys.exit(15)`` wherever the signal
    # lands, after its core worker's C handler has printed a stack) and shutdown leaves it:
    # the caller's handlers are put back as soon as Ray is up, so that a SIGTERM during the
    # points stops the sweep as the caller decided (``crane-hil sweep``: as Ctrl-C does),
    # and again at the end
    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    main = threading.current_thread() is threading.main_thread()

    def give_back() -> None:
        if main:
            for signum, handler in handlers.items():
                signal.signal(signum, handler)

    with tempfile.TemporaryDirectory(prefix="crane-hil-code-") as staged:
        try:
            _init(ray, address, workers, runtime_env(stage_code(Path(staged))))
            give_back()
            yield _session(ray, owned=True)
        finally:
            if ray.is_initialized():
                ray.shutdown()
            give_back()


def _init(ray, address: str | None, workers: int | None, env: dict) -> None:
    """``ray.init``, a local start tried ``START_ATTEMPTS`` times: Ray gives its raylet 30 s
    to register and then raises a bare ``Exception``, which a loaded machine reaches (seen
    at a load of 10 on 2 cores). Any failure is one line."""
    where = f" at {address}" if address else ""
    for attempt in range(1, (1 if address else START_ATTEMPTS) + 1):
        try:
            if address:
                ray.init(address=address, runtime_env=env, logging_level="error",
                         log_to_driver=False)
            else:
                ray.init(num_cpus=workers, runtime_env=env, include_dashboard=False,
                         logging_level="error", log_to_driver=False)
            return
        except Exception as exc:  # noqa: BLE001 - Ray's start-up timeout is a bare Exception
            ray.shutdown()  # what the failed start left running
            error = exc
    raise CraneHilError(f"cannot start or reach Ray{where}"
                        f"{f' ({attempt} attempts)' if attempt > 1 else ''}: "
                        f"{' '.join(str(error).split())}") from error


def _session(ray, owned: bool) -> Session:
    nodes = [n for n in ray.nodes() if n.get("Alive")]
    cpus = int(ray.cluster_resources().get("CPU", 1))
    return Session(ray.get_runtime_context().gcs_address, max(cpus, 1), len(nodes), owned)


def _point_task(point: dict, fmu_bytes: bytes) -> dict:
    import ray

    from hil.sweep.point import run_point

    return run_point(point, fmu_bytes, ray.get_runtime_context().get_node_id())


@functools.cache
def point_task():
    """The Ray remote function that runs one point on one CPU: made once per process, so
    that Ray exports it to the workers once per session (it exports it again for a new one),
    not once per sweep."""
    import ray

    return ray.remote(num_cpus=1, max_retries=0)(_point_task)
