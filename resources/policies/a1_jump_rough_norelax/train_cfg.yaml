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
  desired_kl: 0.003
  entropy_coef: 0.01
  gamma: 0.99
  lam: 1.0
  learning_rate: 5.0e-05
  max_grad_norm: 1.0
  num_learning_epochs: 5
  num_mini_batches: 4
  schedule: adaptive
  symmetry_cfg:
    data_augmentation_func: envs.base.symmetry:mirror_samples
    mirror_loss_coeff: 5.0
    use_data_augmentation: false
    use_mirror_loss: true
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
  adam_betas: []
  advantage_mask: before_takeoff
  check_for_nan: true
  compile: true
  critic_lr_scale: 1.0
  critic_warmup: 0
  experiment_name: a1_jump_rough_norelax
  logger: tensorboard
  max_iterations: 2000
  num_steps_per_env: 24
  obs_groups:
    actor:
    - policy
    critic:
    - policy
    - privileged
  run_name: s18_Apull
  save_interval: 25
  stance_anchor: 10
  std_cap:
    end: 0.25
    end_iteration: 200
    start: 0.25
    start_iteration: 0
seed: 5
