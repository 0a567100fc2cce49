"""legged_jump: trajectory optimisation + RL for quadrupedal jumping with terrain-adaptive landing."""

import os
from pathlib import Path

ROOT_DIR = Path(__file__).resolve().parent.parent
RESOURCES_DIR = ROOT_DIR / "resources"
A1_XML = RESOURCES_DIR / "robots" / "a1" / "a1.xml"
REFERENCES_DIR = RESOURCES_DIR / "robots" / "a1" / "references"
LOGS_DIR = ROOT_DIR / "logs"


def logs_dir() -> Path:
    """Root of all runs: ``logs/`` in the repository, or ``$LEGGED_JUMP_LOGS`` when set (tests, clusters)."""
    return Path(os.environ.get("LEGGED_JUMP_LOGS", LOGS_DIR))

__all__ = ["ROOT_DIR", "RESOURCES_DIR", "A1_XML", "REFERENCES_DIR", "LOGS_DIR", "logs_dir"]
