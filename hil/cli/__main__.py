"""``python -m hil.cli``: the ``crane-hil`` command (the orchestrator starts its nodes so).
Guarded, so that walking the package's modules (tests/test_errors.py) runs nothing."""

import sys

from hil.cli import main

if __name__ == "__main__":
    sys.exit(main())
