asset:
  file: resources/robots/a1/a1.xml
control:
  action_offset: reference
  action_scale: 0.25
  clip_actions: 10.0
  feedforward: true
  feedforward_model: inverse_dynamics
  kd: 0.95
  kp: 20.0
  landing_reflex:
    gain: 2.0
    lead: 0.1
    pitch_weight: 0.3
    retract: 0.5
    retract_pitch_weight: 0.0
  reference_sampling: physics_rate
domain_rand:
  foot_pull_anchor_height: 0.1
  foot_pull_anchor_side:
  - 0.8
  - 1.2
  foot_pull_anchor_x:
  - -0.2
  - 1.0
  foot_pull_prob: 0.2
  foot_pull_rest_length: 0.8
  foot_pull_stiffness:
  - 10.0
  - 50.0
  friction_range:
  - 0.5
  - 1.25
  num_friction_variants: 8
  randomize_friction: true
  trigger_jitter: true
env:
  episode_length_s: 3.0
  num_envs: 512
  seed_terrain: 0
  send_timeouts: true
init_state:
  base_height: 0.27
  default_joint_angles:
  - 0.0
  - 0.896
  - -1.791
  - 0.0
  - 0.896
  - -1.791
  - 0.0
  - 0.896
  - -1.791
  - 0.0
  - 0.896
  - -1.791
  joint_noise: 0.02
  landing_init_prob: 0.3
  landing_init_window:
  - 0.04
  - 0.3
  reference_init_prob: 0.5
observations:
  add_noise: true
  critic_footholds: true
  noise:
    ang_vel: 0.2
    gravity: 0.05
    joint_pos: 0.01
    joint_vel: 1.5
  noise_level: 1.0
  scales:
    ang_vel: 0.25
    joint_pos: 1.0
    joint_vel: 0.05
    lin_vel: 2.0
reference:
  distance: 0.8
  file: ''
  flight_foot_clearance: 0.24
  force_rate: 10.0
  height: 0.0
  landing: default
  lateral: 0.0
  min_flight_time: 0.35
  stance_min_normal_force: 0.15
  stance_support: 3.0
  yaw: 0.0
rewards:
  relaxation: true
  relaxation_from: plan
  scales:
    action_rate: -0.01
    action_smoothness: -0.02
    ang_vel_xy: 0.0
    base_collision: -10.0
    base_pos: 5.0
    base_rot: 2.0
    base_rot_landing: 2.0
    early_takeoff: -10.0
    fall: -10.0
    feet_landing: 10.0
    joint_pos: 2.0
    joint_power: -2.0e-05
    joint_torque: -1.0e-05
    stance_contact: -5.0
    stance_slip: 0.0
    tracking_lost: 0.0
  sigmas:
    base_pos: 0.02
    base_rot: 0.01
    base_rot_landing: 0.25
    feet_landing: 0.1
    joint_pos: 0.2
    joint_pos_landing: 2.0
  tracking_form: legged_gym
sim:
  backend: mujoco
  cone: elliptic
  decimation: 4
  dt: 0.005
  impratio: 10.0
  nthread: 1
termination:
  base_collision: true
  early_takeoff: 0.04
  early_takeoff_feet: 4
  end_after_landing: 0.0
  max_base_pos_error: 0.25
  max_tilt: 1.0
  settled_speed: 0.25
  settled_tilt: 0.2
  tracking_window_after_touchdown: 0.2
terrain:
  curriculum: false
  grid: 0.4
  heights: levels
  kind: discrete_obstacles
  landing_planks:
    fraction: 0.5
    heights:
    - 0.08
    - 0.18
    jitter: 0.02
    lower_prob: 0.5
    margin: 0.3
    scenarios:
    - right
    - left
    - front
    - hind
    - hind
    - hind
    - hind_left
    - hind_right
    - hind_right
    - front_left
    - front_left
    - front_left
    - front_right
    - front_right
    - front_right
    spawn_jitter_scale: 0.3
  max_height: 0.1
  max_init_level: 4
  max_size: 2.0
  min_size: 0.4
  num_levels: 10
  num_obstacles: 1500
  pad_jitter: 0.3
  pad_size:
  - 0.6
  - 0.45
  pad_spacing: 2.0
  platform_size: 5.0
  redraw_spawn: true
  resolution: 0.05
  size:
  - 40.0
  - 40.0
  spawn_jitter:
  - 0.1
  - 0.1
trigger:
  time_range:
  - 0.3
  - 1.0
