"""Install legged_jump (the library) and envs (the legged_gym-style task package).

torch is listed as a plain range: install the CPU wheel first (``pip install torch==2.13.0``)
so that pip does not pull a multi-GB CUDA build to satisfy it. ``constraints.txt`` pins the exact set the
test suite passed with (README's install line uses it); the ranges here are what the library supports.
"""

from setuptools import find_packages, setup

EXTRAS = {
    "video": ["imageio>=2.30", "imageio-ffmpeg>=0.4"],
    "plots": ["matplotlib>=3.7"],
    "export": ["onnx>=1.15", "onnxscript>=0.1", "onnxruntime>=1.17"],
    "test": ["pytest>=7", "ruff>=0.4"],
    # sim.backend=warp (GPU physics; tests run it on warp's CPU device). Tested: mujoco-warp 4.0.0, warp-lang 1.20.1.
    "warp": ["mujoco-warp>=4.0,<4.1", "warp-lang>=1.15,<2"],
}
EXTRAS["all"] = sorted({req for reqs in EXTRAS.values() for req in reqs})

setup(
    name="legged_jump",
    version="0.1.0",
    description="Trajectory optimisation + RL for quadrupedal jumping with terrain-adaptive landing (Unitree A1, MuJoCo).",
    python_requires=">=3.10",
    packages=find_packages(include=["legged_jump", "legged_jump.*", "envs", "envs.*"]),
    package_data={"": ["*.xml", "*.npz", "*.yaml"]},
    install_requires=[
        "torch>=2.3,<3",
        "rsl-rl-lib>=5.5,<5.6",  # the 5.5 API (MLPModel, obs_groups); 5.5.0-5.5.2 tested, 6.x not tested
        "mujoco>=4.0,<5",  # MjSpec, rollout with control_spec; tested with 4.0.1
        "casadi>=3.6,<4",
        "numpy>=1.24,<3",
        "pyyaml>=6.0,<7",
        "scipy>=1.10",  # Fisher's exact test in the evaluation's comparisons (legged_jump.eval.stats)
        "tensorboard>=2.14",
        "tensordict>=0.5",
    ],
    extras_require=EXTRAS,
)
