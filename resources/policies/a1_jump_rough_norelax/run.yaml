task: a1_jump_rough_norelax
created: '2026-12-15T04:54:00'
argv:
- train.py
- --task=a1_jump_rough_norelax
- --num_envs=512
- --max_iterations=200
- --seed
- '1'
- --set
- sim.nthread=1
- --run_name
- s12_ft450
- --init_from
- resources/policies/a1_jump_flat/model_450.pt
init_from: resources/policies/a1_jump_flat/model_450.pt
