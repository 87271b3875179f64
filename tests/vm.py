"""Run pytest on a real SocketCAN vcan0: natively if this kernel has one, else in a QEMU guest.

Some CI/dev kernels have no SocketCAN at all (no ``can``/``vcan`` modules, ``AF_CAN``
sockets fail with EAFNOSUPPORT), so the ``socketcan``-marked tests could never run there.
virtme-ng (``vng``) boots the Debian kernel from ``/boot`` in QEMU with the host's root
filesystem shared into the guest, so the guest runs the same venv python, the same repo
and the same tests at the same paths, on a kernel that does have ``vcan``.

What the guest sees (checked on Debian 12, qemu 7.2, virtme-ng 1.42):

- ``/`` is the host's root over virtiofs, **read-only**. vng only drives the Rust
  virtiofsd; Debian 12 has only qemu 7.2's C one (``/usr/lib/qemu/virtiofsd``), so vng
  would fall back to 9p, whose every stat/open costs ~10 ms in an emulated guest (python
  starts in 5 s, ``import scipy`` takes a minute). :data:`_VIRTIOFSD_SHIM` translates
  vng's flags for the C daemon: file access ~50x faster, boot ~15 s instead of ~35 s. The
  daemon runs as root with no host-side read-only switch; the guest mounts ``/`` read-only
  and runs only our own tests, which on a SocketCAN host would run as root natively anyway.
- vng puts guest-local overlays on ``/etc``, ``/usr``, ``/var``, ``/tmp`` ...: host files
  there are readable, but guest writes vanish, so ``/tmp`` is *not* a way back to the host
  (nor is ``/dev/shm``, a fresh tmpfs).
- so the repo gets ``--overlay-rwdir`` (tests may write ``fmu/build``, ``runs/``,
  ``__pycache__`` ...; the host tree is never touched) and the results come back through
  one ``--rwdir``: a fresh host temp directory, shared read-write at the same path.
- the guest's environment is vng's, not ours: the guest script sets what pytest needs.

KVM hangs at boot on this machine, so the guest always runs emulated (``--disable-kvm``):
its CPU is ~12-15x slower than the host's.
"""

from __future__ import annotations

import functools
import glob
import os
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
IN_GUEST_ENV = "CRANE_HIL_IN_GUEST"
CHANNEL_ENV = "CRANE_HIL_SOCKETCAN_CHANNEL"


def in_guest() -> bool:
    """True inside the QEMU guest that :func:`run_in_guest` started."""
    return os.environ.get(IN_GUEST_ENV) == "1"


def _iface_up(name: str) -> bool:
    try:
        return bool(int(Path(f"/sys/class/net/{name}/flags").read_text(), 16) & 1)  # IFF_UP
    except (OSError, ValueError):
        return False


def _can_bind(name: str) -> bool:
    """A CAN_RAW socket binds to ``name``: python's AF_CAN constant alone proves nothing,
    the kernel may still refuse the address family."""
    try:
        with socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW) as s:
            s.bind((name,))
        return True
    except (AttributeError, OSError):
        return False


@functools.cache
def socketcan_available() -> bool:
    """SocketCAN usable natively on the test channel ($CRANE_HIL_SOCKETCAN_CHANNEL, default
    vcan0): up and bindable, or, for a ``vcan*`` name as root, created here with
    ``modprobe vcan`` + ``ip link add`` + ``ip link set up``. Cached: it may run commands."""
    channel = os.environ.get(CHANNEL_ENV, "vcan0")
    if not hasattr(socket, "AF_CAN"):
        return False
    if not _iface_up(channel) and channel.startswith("vcan") and os.geteuid() == 0:
        for cmd in (["modprobe", "vcan"], ["ip", "link", "add", "dev", channel, "type", "vcan"],
                    ["ip", "link", "set", "up", channel]):
            try:  # failures are fine (e.g. the link exists but is down): checked below
                subprocess.run(cmd, capture_output=True, timeout=30, check=False)
            except (OSError, subprocess.TimeoutExpired):
                break
    return _iface_up(channel) and _can_bind(channel)


def _venv_bin() -> Path:
    return Path(sys.executable).parent


def _search_path() -> str:
    """PATH with the venv's bin first: vng runs ``virtme-run`` from PATH."""
    return os.pathsep.join([str(_venv_bin()), os.environ.get("PATH", "/usr/sbin:/usr/bin")])


C_VIRTIOFSD = "/usr/lib/qemu/virtiofsd"
# vng runs "virtiofsd --socket-path S --shared-dir D --cache C ..." (Rust flags) and waits
# for S.pid; this speaks them to the C daemon and writes S.pid once the socket is there.
_VIRTIOFSD_SHIM = f"""#!/bin/sh
case "$1" in --version) exec {C_VIRTIOFSD} --version;; --help) exit 0;; esac
cache=auto
while [ $# -gt 0 ]; do
  case "$1" in --socket-path) sock=$2; shift;; --shared-dir) dir=$2; shift;;
               --cache) cache=$2; shift;; esac
  shift
done
ulimit -n 1048576 2>/dev/null  # one fd per inode the guest holds: room for a large tree
{C_VIRTIOFSD} --socket-path="$sock" -o source="$dir",cache="$cache",sandbox=chroot,log_level=err &
pid=$!
while [ ! -S "$sock" ] && kill -0 $pid 2>/dev/null; do sleep 0.05; done
echo $pid > "$sock.pid"
wait $pid
"""


def _needs_virtiofsd_shim() -> bool:
    """True when the only virtiofsd is qemu's C one (its help has ``-o source=``)."""
    if shutil.which("virtiofsd") or not os.access(C_VIRTIOFSD, os.X_OK):
        return False
    help_text = subprocess.run([C_VIRTIOFSD, "--help"], capture_output=True, text=True).stdout
    return "-o source=" in help_text


def _kernel() -> str | None:
    kernels = sorted(glob.glob("/boot/vmlinuz-*"))
    return kernels[-1] if kernels else None


def guest_available() -> tuple[bool, str]:
    """(True, "") if a guest can be booted, else (False, what is missing and how to get it)."""
    path = _search_path()
    need = {
        "vng": "vng (pip install virtme-ng into the venv)",
        "qemu-system-x86_64": "qemu-system-x86_64 (apt-get install qemu-system-x86)",
        "busybox": "busybox for vng's initramfs (apt-get install busybox-static)",
        "modprobe": "modprobe for 'modprobe vcan' in the guest (apt-get install kmod)",
        "ip": "ip for 'ip link add vcan0' in the guest (apt-get install iproute2)",
    }
    missing = [why for tool, why in need.items() if shutil.which(tool, path=path) is None]
    if _kernel() is None:
        missing.append("a kernel /boot/vmlinuz-* (apt-get install linux-image-amd64)")
    if missing:
        return False, "missing: " + "; ".join(missing) + " (or run .ci/install-vm.sh)"
    return True, ""


@dataclass
class GuestResult:
    """Outcome of one guest run. ``error`` is set when the guest or its vcan0 never got as
    far as pytest (then the counts are 0); otherwise ``exit_code`` is pytest's."""

    exit_code: int
    stdout: str
    stderr: str
    error: str | None = None
    boot_s: float | None = None  # vng start -> guest script running
    total_s: float = 0.0
    tests: int = 0
    failures: int = 0
    errors: int = 0
    skipped: int = 0
    cases: list[tuple[str, str]] = field(default_factory=list)  # (classname::name, outcome)

    @property
    def executed(self) -> int:
        return self.tests - self.skipped

    def summary(self) -> str:
        """Everything a failing assertion should show."""
        cases = "\n".join(f"  {outcome:8} {name}" for name, outcome in self.cases)
        return (f"exit={self.exit_code} error={self.error} boot={self.boot_s} s "
                f"total={self.total_s:.1f} s tests={self.tests} failures={self.failures} "
                f"errors={self.errors} skipped={self.skipped}\n{cases}\n"
                f"--- guest stdout (tail) ---\n{self.stdout[-6000:]}\n"
                f"--- guest stderr (tail) ---\n{self.stderr[-3000:]}")


def _parse_junit(path: Path, result: GuestResult) -> None:
    root = ET.parse(path).getroot()
    for suite in root.iter("testsuite"):
        for attr in ("tests", "failures", "errors", "skipped"):
            setattr(result, attr, getattr(result, attr) + int(suite.get(attr, 0)))
    for case in root.iter("testcase"):
        kinds = [c.tag for c in case if c.tag in ("failure", "error", "skipped")]
        result.cases.append((f"{case.get('classname')}::{case.get('name')}",
                             kinds[0] if kinds else "passed"))


_GUEST_SCRIPT = """\
echo up > {out}/booted
cd {repo} || {{ echo "guest: repo {repo} not visible" >&2; exit 90; }}
[ -x {python} ] || {{ echo "guest: python {python} not visible" >&2; exit 91; }}
modprobe vcan && ip link add dev vcan0 type vcan && ip link set up vcan0 \\
  || {{ echo "guest: could not create vcan0" >&2; exit 92; }}
echo up > {out}/vcan
# bytecode goes to the repo's overlay (never the host), so each of the bench's child
# processes does not compile the repo's modules again under emulation; only the repo's
# packages: compileall walks (and stats) a whole tree, and the venv inside a clone holds
# more files than the host's virtiofsd may keep open (20,000 here, with Ray installed)
unset PYTHONDONTWRITEBYTECODE
{python} -m compileall -q hil controller tests >/dev/null
export {env} HOME=/root
exec {python} -m pytest {args} --junitxml={out}/junit.xml
"""
_SETUP_ERRORS = {90: "the repo is not visible in the guest",
                 91: "the venv python is not visible in the guest",
                 92: "vcan0 could not be created in the guest"}


def _watch(proc: subprocess.Popen, marker: Path, t0: float, booted: list[float]) -> None:
    """Boot time: until the guest script's first line has written ``marker``."""
    while proc.poll() is None and not marker.exists():
        time.sleep(0.1)
    if marker.exists():
        booted.append(time.monotonic() - t0)


def run_in_guest(pytest_args: list[str], timeout_s: int = 600) -> GuestResult:
    """Boot a vng guest (emulated), create vcan0, run ``<venv python> -m pytest <args>`` in
    the repo with CRANE_HIL_IN_GUEST=1, and return its exit code, output and junit counts.

    The guest is killed (whole process group) after ``timeout_s``."""
    ok, missing = guest_available()
    if not ok:
        return GuestResult(-1, "", "", error=f"no guest: {missing}")
    out = Path(tempfile.mkdtemp(prefix="crane-vm-"))
    env_pass = [f"{IN_GUEST_ENV}=1"] + [f"{k}={shlex.quote(os.environ[k])}"
                                         for k in (CHANNEL_ENV, "CRANE_HIL_REFERENCE_LOG")
                                         if k in os.environ]
    script = _GUEST_SCRIPT.format(out=shlex.quote(str(out)), repo=shlex.quote(str(REPO)),
                                  python=shlex.quote(sys.executable), env=" ".join(env_pass),
                                  args=shlex.join(pytest_args))
    (out / "guest.sh").write_text(script)
    path = _search_path()
    if _needs_virtiofsd_shim():
        (out / "bin").mkdir()
        (out / "bin" / "virtiofsd").write_text(_VIRTIOFSD_SHIM)
        (out / "bin" / "virtiofsd").chmod(0o755)
        path = os.pathsep.join([str(out / "bin"), path])
    cmd = [shutil.which("vng", path=path), "--run", _kernel(), "--disable-kvm",
           "--memory", "2G", "--cpus", "2", f"--rwdir={out}", f"--overlay-rwdir={REPO}",
           "--cwd", str(REPO), "--exec", f"sh {shlex.quote(str(out / 'guest.sh'))}"]
    # Pipes, not files: vng hands QEMU /proc/self/fd/1 and /2, which QEMU reopens (twice
    # each); regular files would get one offset per open and overwrite each other.
    # stdin must not be a terminal either: vng would leave it in raw mode.
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, errors="replace",
                            env={**os.environ, "PATH": path}, start_new_session=True)
    booted: list[float] = []
    watcher = threading.Thread(target=_watch, args=(proc, out / "booted", t0, booted))
    watcher.start()
    timed_out = False
    try:
        stdout, stderr = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)  # vng, its qemu and virtiofsd daemons
        stdout, stderr = proc.communicate()
        timed_out = True
    watcher.join()
    boot_s = booted[0] if booted else None
    result = GuestResult(proc.returncode, stdout, stderr, boot_s=boot_s,
                         total_s=time.monotonic() - t0)
    if timed_out:
        result.error = f"guest killed after {timeout_s} s" + ("" if boot_s else " (never booted)")
    elif boot_s is None:
        result.error = f"guest failed to boot (vng exit {proc.returncode})"
    elif not (out / "vcan").exists():
        result.error = _SETUP_ERRORS.get(proc.returncode, "guest setup failed")
    if (out / "junit.xml").exists():
        _parse_junit(out / "junit.xml", result)
    shutil.rmtree(out, ignore_errors=True)
    return result
