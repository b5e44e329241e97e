"""Run the command line with one library function made to stall after it has run once.

``python -m tests.adversarial._stall MODULE:FUNCTION MARKER ARGS...`` runs
``microtopo ARGS...`` where the first call of ``FUNCTION`` does its work, creates the file
``MARKER`` and then sleeps: a test waits for the marker and signals the process at a known
point of the job (outputs half written, scratch files on disk) instead of racing it.
"""

from __future__ import annotations

import importlib
import sys
import time
from pathlib import Path
from typing import Any


def main() -> int:
    target, marker, *args = sys.argv[1:]
    module_name, name = target.split(":")
    module = importlib.import_module(module_name)
    original = getattr(module, name)

    def stalled(*a: Any, **k: Any) -> Any:
        result = original(*a, **k)
        Path(marker).touch()
        time.sleep(120)
        return result

    setattr(module, name, stalled)
    from microtopo.cli import main as cli

    return cli(args)


if __name__ == "__main__":
    sys.exit(main())
