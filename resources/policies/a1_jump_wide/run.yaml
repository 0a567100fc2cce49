task: a1_jump_wide
created: '2026-12-15T05:48:53'
argv:
- train.py
- --task=a1_jump_wide
- --num_envs=512
- --max_iterations=400
- --seed
- '1'
- --set
- sim.nthread=1
- --run_name
- s12_ft450_r
- --resume
- --load_run
- logs/a1_jump_wide/Dec15_05-03-44_s12_ft450
- --checkpoint
- '199'
