task: a1_jump_flat
created: '2026-12-15T07:02:31'
argv:
- train.py
- --task=a1_jump_flat
- --num_envs=512
- --max_iterations=150
- --seed
- '1'
- --set
- sim.nthread=1
- --run_name
- s13_clear24
- --init_from
- resources/policies/a1_jump_flat/model_450.pt
init_from: resources/policies/a1_jump_flat/model_450.pt
