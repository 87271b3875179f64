"""Where the repository's files are: configs, the FMU sources, the bench's cache.

The bench runs from a checkout (``pip install -e .``); every path to a file of the
repository is derived here, once.
"""

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
CONFIGS = REPO_ROOT / "configs"
BUS_CONFIGS = CONFIGS / "bus"
DBC = CONFIGS / "crane.dbc"
FMU_DIR = REPO_ROOT / "fmu"
CACHE = REPO_ROOT / ".cache"
