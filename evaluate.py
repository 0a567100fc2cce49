"""Evaluate a jump policy in the paper's landing experiments (simulation): scores, energy, figures.

    python evaluate.py --task=a1_jump_rough                                  # latest run, landing grid
    python evaluate.py --task=a1_jump_rough --load_run Dec14_18-00-00 --checkpoint 500 --suite all
    python evaluate.py --task=a1_jump_rough --policy logs/a1_jump_rough/<run>/exported/policy.onnx --sim_dt 0.001
    python evaluate.py --task=a1_jump_rough --policy zero --scenarios front,FR/RL --heights 0.05 --trials 4
    python evaluate.py --compare DIR_A,DIR_B --labels proposed,ablation --out logs/eval/compare

The protocol and every threshold: docs/evaluation.md.
"""

from __future__ import annotations

import sys

from legged_jump.eval.suite import main

if __name__ == "__main__":
    try:
        main(sys.argv[1:])
    except (ValueError, FileNotFoundError, KeyError) as exc:
        sys.exit(f"evaluate.py: error: {exc}")
