task: a1_jump_narrow
created: '2026-12-15T08:05:04'
argv:
- train.py
- --task=a1_jump_narrow
- --num_envs=512
- --max_iterations=250
- --seed
- '1'
- --set
- sim.nthread=1
- --run_name
- s13_ft_flat149
- --init_from
- /work/main/resources/policies/a1_jump_flat/model_149.pt
init_from: /work/main/resources/policies/a1_jump_flat/model_149.pt
