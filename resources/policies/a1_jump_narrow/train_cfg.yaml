actor:
  activation: elu
  class_name: MLPModel
  distribution_cfg:
    class_name: GaussianDistribution
    init_std: 0.5
  hidden_dims:
  - 512
  - 256
  - 128
  obs_normalization: false
algorithm:
  class_name: PPO
  clip_param: 0.2
  desired_kl: 0.01
  entropy_coef: 0.01
  gamma: 0.99
  lam: 0.95
  learning_rate: 0.001
  max_grad_norm: 1.0
  num_learning_epochs: 5
  num_mini_batches: 4
  schedule: adaptive
  use_clipped_value_loss: true
  value_loss_coef: 1.0
critic:
  activation: elu
  class_name: MLPModel
  hidden_dims:
  - 512
  - 256
  - 128
  obs_normalization: false
device: cpu
runner:
  check_for_nan: true
  experiment_name: a1_jump_narrow
  logger: tensorboard
  max_iterations: 250
  num_steps_per_env: 24
  obs_groups:
    actor:
    - policy
    critic:
    - policy
    - privileged
  run_name: s14_n_clear24_rot5
  save_interval: 25
seed: 1
