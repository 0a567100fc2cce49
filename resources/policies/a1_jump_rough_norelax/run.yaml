task: a1_jump_rough_norelax
created: '2026-12-15T07:43:47'
argv:
- train.py
- --task=a1_jump_rough_norelax
- --num_envs=512
- --max_iterations=200
- --seed
- '1'
- --set
- sim.nthread=1
- --resume
- --load_run
- Dec15_07-02-31_s13_clear24
- --checkpoint
- '149'
