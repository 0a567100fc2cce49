task: a1_jump_rough_norelax
created: '2026-12-18T10:17:59'
argv:
- train.py
- --task=a1_jump_rough_norelax
- --resume
- --load_run
- /work/main/logs/a1_jump_rough_norelax/Dec18_09-38-59_s7_ablation
- --max_iterations=1500
- --num_envs=512
- --seed=1
- --threads=1
- --set
- train.runner.save_interval=25
- --set
- termination.end_after_landing=0.0
- --run_name
- s7_ablation_r1
