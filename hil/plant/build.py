"""Build the gantry-crane plant FMU from its C sources, cached by content hash.

The crane is an FMI 2.0 and an FMI 3.0 Co-Simulation FMU from the same equations:
``fmu/src/model.c`` holds eq. (25) and ``fmu/src/variables.h`` the variables' checks; the
FMI 2.0 glue is ``fmu/src/fmi2_cs.c`` with ``fmu/modelDescription.xml``, the FMI 3.0 glue
``fmu/fmi3/fmi3_cs.c`` with ``fmu/fmi3/modelDescription.xml`` and
``fmu/fmi3/buildDescription.xml`` (both model descriptions are written from one table,
``hil.plant.crane_md``). This module compiles one of them with gcc against the FMI headers
shipped with fmpy and zips

    modelDescription.xml
    binaries/linux64/crane.so         (FMI 3.0: binaries/x86_64-linux/crane.so)
    sources/*.c, sources/*.h          (FMI 3.0: and sources/buildDescription.xml)

into ``fmu/build/crane-<hash12>.fmu`` (FMI 3.0: ``crane3-<hash12>.fmu``). ``<hash12>`` starts
the sha256 over the sources, the model description, the FMI headers and the gcc command
line, so an edit to any of them gives a new file name and everything else is reused.

Builds run in a private temporary directory next to the output and end with an atomic
``os.replace``: two processes building at once both succeed, and a reader never sees
a half-written FMU. Old ``crane-*.fmu`` files are left alone (another process may be
about to open one); ``fmu/build`` is gitignored and can be deleted at any time.

Use :func:`fmu_path` to get the FMU (``fmi_version=3`` for the FMI 3.0 one); the CLI's
``crane-hil fmu build`` calls :func:`build_fmu`.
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
FMI3_DIR = FMU_DIR / "fmi3"
BUILD_DIR = FMU_DIR / "build"
FMI2_GLUE = "fmi2_cs.c"  # in SRC_DIR; the FMI 3.0 FMU takes the rest of SRC_DIR

GCC = "gcc"
CFLAGS = ("-shared", "-fPIC", "-O2", "-std=c99", "-Wall", "-Wextra", "-Werror")
LIBS = ("-lm",)
FMI2_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
FMI3_HEADERS = ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")
PLATFORM = "linux64"  # fmpy's name of this platform, and the FMI 2.0 binaries/ folder
BINARY = f"binaries/{PLATFORM}/{MODEL_IDENTIFIER}.so"
FMI3_BINARY = f"binaries/x86_64-linux/{MODEL_IDENTIFIER}.so"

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


def _archived_sources(fmi_version: int = 2) -> list[Path]:
    """The ``.c`` and ``.h`` files compiled and shipped in ``sources/``: the top of
    ``SRC_DIR`` (FMI 3.0: without the FMI 2.0 glue, with ``fmu/fmi3/*.c``)."""
    shared = [p for p in _source_files() if p.parent == SRC_DIR and p.suffix in {".c", ".h"}]
    if fmi_version == 2:
        return shared
    glue = sorted(FMI3_DIR.glob("*.c"))
    return [p for p in shared if p.name != FMI2_GLUE] + glue


def _model_description(fmi_version: int) -> Path:
    return MODEL_DESCRIPTION if fmi_version == 2 else FMI3_DIR / "modelDescription.xml"


def _binary(fmi_version: int) -> str:
    return BINARY if fmi_version == 2 else FMI3_BINARY


def gcc_command(fmi_version: int = 2) -> list[str]:
    """The gcc command line, run in the staging directory (sources copied to ``sources/``).

    It holds no temporary path, so it can be part of the content hash.
    """
    c_files = [f"sources/{p.name}" for p in _archived_sources(fmi_version) if p.suffix == ".c"]
    return [
        GCC, *CFLAGS,
        "-I", "sources",
        "-I", str(fmi_headers_dir()),
        "-o", _binary(fmi_version),
        *c_files,
        *LIBS,
    ]


def content_hash(fmi_version: int = 2) -> str:
    """sha256 (hex) of the sources, the model description (FMI 3.0: and the build
    description), FMI headers and gcc command line."""
    digest = hashlib.sha256(_RECIPE_VERSION)

    def add(label: str, data: bytes) -> None:
        # Length-prefixed, so no two different inputs give the same byte stream.
        for part in (label.encode(), data):
            digest.update(len(part).to_bytes(8, "little"))
            digest.update(part)

    for path in _source_files():
        add("src/" + path.relative_to(SRC_DIR).as_posix(), path.read_bytes())
    add("modelDescription.xml", _model_description(fmi_version).read_bytes())
    if fmi_version == 3:
        for path in sorted(p for p in FMI3_DIR.rglob("*") if p.is_file()):
            add("fmi3/" + path.relative_to(FMI3_DIR).as_posix(), path.read_bytes())
    for name in FMI2_HEADERS if fmi_version == 2 else FMI3_HEADERS:
        add("fmi/" + name, (fmi_headers_dir() / name).read_bytes())
    add("gcc", "\0".join(gcc_command(fmi_version)).encode())
    return digest.hexdigest()


def _output_path(digest: str, fmi_version: int = 2) -> Path:
    stem = MODEL_IDENTIFIER if fmi_version == 2 else f"{MODEL_IDENTIFIER}3"
    return BUILD_DIR / f"{stem}-{digest[:12]}.fmu"


def fmu_path(fmi_version: int = 2) -> Path:
    """Path of the plant FMU (FMI 2.0 or 3.0) for the current sources, built only if needed."""
    return build_fmu(force=False, fmi_version=fmi_version)


def build_fmu(force: bool = False, fmi_version: int = 2) -> Path:
    """Build the plant FMU unless an up-to-date one exists (``force=True``: always build).

    Returns:
        ``fmu/build/crane-<hash12>.fmu`` (FMI 3.0: ``crane3-<hash12>.fmu``).

    Raises:
        FmuBuildError: gcc is missing or fails (the message carries gcc's stderr),
            or this platform is not linux64.
    """
    digest = content_hash(fmi_version)
    target = _output_path(digest, fmi_version)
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
        sources = _archived_sources(fmi_version)
        binary = _binary(fmi_version)
        (stage / "sources").mkdir()
        for src in sources:
            shutil.copyfile(src, stage / "sources" / src.name)
        (stage / binary).parent.mkdir(parents=True)
        _compile(gcc_command(fmi_version), cwd=stage)

        staged_fmu = stage / target.name
        with zipfile.ZipFile(staged_fmu, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            _add(zf, "modelDescription.xml", _model_description(fmi_version).read_bytes())
            _add(zf, binary, (stage / binary).read_bytes(), mode=0o755)
            for src in sources:
                _add(zf, f"sources/{src.name}", src.read_bytes())
            if fmi_version == 3:
                _add(zf, "sources/buildDescription.xml",
                     (FMI3_DIR / "buildDescription.xml").read_bytes())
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
            f"gcc failed (exit code {e.returncode}) building {command[command.index('-o') + 1]} "
            f"from {SRC_DIR}:\n"
            f"{e.stderr.strip()}"
        ) from e


def _add(zf: zipfile.ZipFile, name: str, data: bytes, mode: int = 0o644) -> None:
    info = zipfile.ZipInfo(name, date_time=_ZIP_DATE_TIME)
    info.compress_type = zipfile.ZIP_DEFLATED
    info.external_attr = (0o100000 | mode) << 16  # regular file with permissions
    zf.writestr(info, data)
