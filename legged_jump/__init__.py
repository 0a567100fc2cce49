"""legged_jump: trajectory optimisation + RL for quadrupedal jumping with terrain-adaptive landing."""

from pathlib import Path

ROOT_DIR = Path(__file__).resolve().parent.parent
RESOURCES_DIR = ROOT_DIR / "resources"
A1_XML = RESOURCES_DIR / "robots" / "a1" / "a1.xml"
REFERENCES_DIR = RESOURCES_DIR / "robots" / "a1" / "references"
LOGS_DIR = ROOT_DIR / "logs"

__all__ = ["ROOT_DIR", "RESOURCES_DIR", "A1_XML", "REFERENCES_DIR", "LOGS_DIR"]
