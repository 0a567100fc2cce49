"""Make the top-level scripts (train.py, play.py, evaluate.py) importable from tests."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def set_fields(cfg, changes: dict, sep: str = "__"):
    """Set nested config fields named by paths (``{"termination__max_tilt": 0.3}``; ``sep="."`` for dotted names)
    and return ``cfg``: one way for the tests to vary a task config."""
    for path, value in changes.items():
        *parents, last = path.split(sep)
        node = cfg
        for part in parents:
            node = getattr(node, part)
        setattr(node, last, value)
    return cfg
