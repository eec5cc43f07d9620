seed: 0
device: cpu
num_steps_per_env: 24
max_iterations: 100
save_interval: 25
experiment_name: focusnav_distill_gallant
run_name: ''
logger: tensorboard
obs_groups:
  student:
  - student
  teacher:
  - teacher
student:
  class_name: focusnav.learning.distillation:StudentModel
  model_cfg:
    method: gallant
    proprio_dim: 93
    command_dim: 4
    num_actions: 29
    grid:
      x_range:
      - -1.0
      - 4.0
      y_range:
      - -2.0
      - 2.0
      z_range:
      - -2.0
      - 1.0
      xy_resolution: 0.125
      z_resolution: 0.3
    vfe_channels: 8
    conv3d_channels: 16
    bev_channels: 32
    traversability_skip: true
    patch_centres: conv
    patch: 2
    d_model: 64
    num_heads: 4
    ff_dim: 128
    encoder_layers: 1
    decoder_layers: 1
    num_waypoints: 5
    pe_wavelengths:
    - 1.0
    - 10.0
    wgsca_init_gain: 3.0
    gru_hidden: 128
    head: prior
    prior: fastsac
    steer: true
    steer_dock: 1.0
    action_scale:
    - 0.5475464463233948
    - 0.3506614565849304
    - 0.5475464463233948
    - 0.3506614565849304
    - 0.4385773241519928
    - 0.4385773241519928
    - 0.5475464463233948
    - 0.3506614565849304
    - 0.5475464463233948
    - 0.3506614565849304
    - 0.4385773241519928
    - 0.4385773241519928
    - 0.5475464463233948
    - 0.4385773241519928
    - 0.4385773241519928
    - 0.4385773241519928
    - 0.4385773241519928
    - 0.4385773241519928
    - 0.4385773241519928
    - 0.4385773241519928
    - 0.07450087368488312
    - 0.07450087368488312
    - 0.4385773241519928
    - 0.4385773241519928
    - 0.4385773241519928
    - 0.4385773241519928
    - 0.4385773241519928
    - 0.07450087368488312
    - 0.07450087368488312
    gate_hidden: 64
    gumbel_tau: 1.0
    lambda_reg: 0.1
    lambda_t: 1.0
    lambda_p: 1.0
    lambda_g: 0.1
  proprio_terms:
  - base_ang_vel
  - projected_gravity
  - joint_pos
  - joint_vel
  - actions
teacher:
  class_name: MLPModel
  hidden_dims:
  - 8
algorithm:
  class_name: focusnav.learning.distillation:StudentDistillation
  num_learning_epochs: 8
  gradient_length: 15
  learning_rate: 0.0003
  max_grad_norm: 1.0
  loss_type: mse
  beta_start: 0.5
  beta_decay: 0.99
  beta_min: 0.0
  freeze_perception: true
  replay_rollouts: 128
  freeze_waypoints: true
  rollouts_per_batch: 4
  lambda_cmd: 10.0
  seed: 0
  rnd_cfg: null
  symmetry_cfg: null
check_for_nan: true
upload_model: false
multi_gpu: null
