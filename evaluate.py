"""Evaluate a jump policy in the paper's landing experiments (simulation): scores, energy, figures.

    python evaluate.py --task=a1_jump_rough                                  # latest run, landing grid
    python evaluate.py --task=a1_jump_rough --load_run Dec14_18-00-00 --checkpoint 500 --suite all
    python evaluate.py --task=a1_jump_rough --policy logs/a1_jump_rough/<run>/exported/policy.onnx --sim_dt 0.001
    python evaluate.py --task=a1_jump_rough --policy zero --scenarios front,FR/RL --heights 0.05 --trials 4
    python evaluate.py --compare DIR_A,DIR_B --labels proposed,ablation --out logs/eval/compare
    python evaluate.py --rescore OLD_DIR --out NEW_DIR          # earlier results under today's scoring rules

The protocol and every threshold: docs/evaluation.md. A user error (bad flag value, unloadable policy, taken or
unwritable --out) exits with one line and status 1 before anything is simulated or written.
"""

from __future__ import annotations

import sys

import envs  # noqa: F401  (registers the tasks: the scripts join the task package and the library)
from legged_jump.eval.cli import main
from legged_jump.utils.helpers import run_cli

if __name__ == "__main__":
    run_cli(main, sys.argv[1:])
