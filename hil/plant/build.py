"""Build the gantry-crane plant FMU from its C sources, cached by content hash.

The FMU (``fmu/``) is FMI 2.0 Co-Simulation: ``fmu/src/model.c`` holds eq. (25), the
FMI glue is ``fmu/src/fmi2_cs.c``, the interface ``fmu/modelDescription.xml``. This
module compiles them with gcc against the FMI 2.0 headers shipped with fmpy and zips

    modelDescription.xml
    binaries/linux64/crane.so
    sources/*.c, sources/*.h

into ``fmu/build/crane-<hash12>.fmu``. ``<hash12>`` starts the sha256 over every file under
``fmu/src``, ``modelDescription.xml``, the FMI headers and the gcc command line, so an
edit to any of them gives a new file name and everything else is reused.

Builds run in a private temporary directory next to the output and end with an atomic
``os.replace``: two processes building at once both succeed, and a reader never sees
a half-written FMU. Old ``crane-*.fmu`` files are left alone (another process may be
about to open one); ``fmu/build`` is gitignored and can be deleted at any time.

Use :func:`fmu_path` to get the FMU; the CLI's ``crane-hil fmu build`` calls
:func:`build_fmu`.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import zipfile
from pathlib import Path

import fmpy

from hil.errors import FmuBuildError

from hil.paths import FMU_DIR

MODEL_IDENTIFIER = "crane"
SRC_DIR = FMU_DIR / "src"
MODEL_DESCRIPTION = FMU_DIR / "modelDescription.xml"
BUILD_DIR = FMU_DIR / "build"

GCC = "gcc"
CFLAGS = ("-shared", "-fPIC", "-O2", "-std=c99", "-Wall", "-Wextra", "-Werror")
LIBS = ("-lm",)
FMI2_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
PLATFORM = "linux64"
BINARY = f"binaries/{PLATFORM}/{MODEL_IDENTIFIER}.so"

# Bump when the archive layout below changes without any input file changing.
_RECIPE_VERSION = b"crane-fmu-recipe-1"
# Fixed zip timestamps, so the archive depends on its content only.
_ZIP_DATE_TIME = (1980, 1, 1, 0, 0, 0)


def fmi_headers_dir() -> Path:
    """Directory of the FMI 2.0 C headers that ship with fmpy (``fmpy/c-code``)."""
    return Path(os.path.join(os.path.dirname(fmpy.__file__), "c-code"))


def _source_files() -> list[Path]:
    """Every file under ``SRC_DIR``, sorted, so the hash does not depend on listing order."""
    return sorted(p for p in SRC_DIR.rglob("*") if p.is_file())


def _archived_sources() -> list[Path]:
    """The ``.c`` and ``.h`` files at the top of ``SRC_DIR``: compiled and shipped in ``sources/``."""
    return [p for p in _source_files() if p.parent == SRC_DIR and p.suffix in {".c", ".h"}]


def gcc_command() -> list[str]:
    """The gcc command line, run in the staging directory (sources copied to ``sources/``).

    It holds no temporary path, so it can be part of the content hash.
    """
    c_files = [f"sources/{p.name}" for p in _archived_sources() if p.suffix == ".c"]
    return [
        GCC, *CFLAGS,
        "-I", "sources",
        "-I", str(fmi_headers_dir()),
        "-o", BINARY,
        *c_files,
        *LIBS,
    ]


def content_hash() -> str:
    """sha256 (hex) of the sources, modelDescription.xml, FMI headers and gcc command line."""
    digest = hashlib.sha256(_RECIPE_VERSION)

    def add(label: str, data: bytes) -> None:
        # Length-prefixed, so no two different inputs give the same byte stream.
        for part in (label.encode(), data):
            digest.update(len(part).to_bytes(8, "little"))
            digest.update(part)

    for path in _source_files():
        add("src/" + path.relative_to(SRC_DIR).as_posix(), path.read_bytes())
    add("modelDescription.xml", MODEL_DESCRIPTION.read_bytes())
    for name in FMI2_HEADERS:
        add("fmi/" + name, (fmi_headers_dir() / name).read_bytes())
    add("gcc", "\0".join(gcc_command()).encode())
    return digest.hexdigest()


def _output_path(digest: str) -> Path:
    return BUILD_DIR / f"{MODEL_IDENTIFIER}-{digest[:12]}.fmu"


def fmu_path() -> Path:
    """Path of the plant FMU for the current sources, building it only if needed."""
    return build_fmu(force=False)


def build_fmu(force: bool = False) -> Path:
    """Build the plant FMU unless an up-to-date one exists (``force=True``: always build).

    Returns:
        ``fmu/build/crane-<hash12>.fmu``.

    Raises:
        FmuBuildError: gcc is missing or fails (the message carries gcc's stderr),
            or this platform is not linux64.
    """
    digest = content_hash()
    target = _output_path(digest)
    if target.is_file() and not force:
        return target

    if fmpy.platform != PLATFORM:
        raise FmuBuildError(
            f"the crane FMU is built for {PLATFORM} only, this platform is {fmpy.platform}"
        )
    if shutil.which(GCC) is None:
        raise FmuBuildError(
            f"cannot build the crane FMU: the C compiler {GCC!r} was not found on PATH "
            "(install gcc, e.g. apt-get install gcc)"
        )

    BUILD_DIR.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f".{target.stem}-", dir=BUILD_DIR) as tmp:
        stage = Path(tmp)
        sources = _archived_sources()
        (stage / "sources").mkdir()
        for src in sources:
            shutil.copyfile(src, stage / "sources" / src.name)
        (stage / BINARY).parent.mkdir(parents=True)
        _compile(gcc_command(), cwd=stage)

        staged_fmu = stage / target.name
        with zipfile.ZipFile(staged_fmu, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            _add(zf, "modelDescription.xml", MODEL_DESCRIPTION.read_bytes())
            _add(zf, BINARY, (stage / BINARY).read_bytes(), mode=0o755)
            for src in sources:
                _add(zf, f"sources/{src.name}", src.read_bytes())
        os.replace(staged_fmu, target)
    return target


def _compile(command: list[str], cwd: Path) -> None:
    """Run gcc; turn a failure into FmuBuildError with gcc's diagnostics."""
    try:
        subprocess.run(command, cwd=cwd, check=True, capture_output=True, text=True)
    except FileNotFoundError as e:
        raise FmuBuildError(f"cannot build the crane FMU: the C compiler {command[0]!r} was not found") from e
    except subprocess.CalledProcessError as e:
        raise FmuBuildError(
            f"gcc failed (exit code {e.returncode}) building {BINARY} from {SRC_DIR}:\n"
            f"{e.stderr.strip()}"
        ) from e


def _add(zf: zipfile.ZipFile, name: str, data: bytes, mode: int = 0o644) -> None:
    info = zipfile.ZipInfo(name, date_time=_ZIP_DATE_TIME)
    info.compress_type = zipfile.ZIP_DEFLATED
    info.external_attr = (0o100000 | mode) << 16  # regular file with permissions
    zf.writestr(info, data)
