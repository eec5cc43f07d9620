seed: 1
num_steps_per_env: 24
max_iterations: 400
obs_groups:
  actor:
  - actor
  - maps
  critic:
  - critic
  - maps
save_interval: 10
experiment_name: focusnav_oracle
run_name: ''
logger: tensorboard
wandb_project: mjlab
wandb_tags: []
resume: false
load_run: .*
load_checkpoint: model_.*.pt
clip_actions: null
upload_model: true
class_name: OnPolicyRunner
actor:
  hidden_dims:
  - 512
  - 256
  - 128
  activation: elu
  obs_normalization: true
  cnn_cfg:
    output_channels:
    - 16
    - 32
    - 32
    kernel_size:
    - 3
    - 3
    - 3
    stride:
    - 2
    - 2
    - 2
    activation: elu
    padding: none
    flatten: true
  distribution_cfg:
    class_name: GaussianDistribution
    init_std: 1.0
    std_type: scalar
  rnn_type: null
  rnn_hidden_dim: 256
  rnn_num_layers: 1
  class_name: CNNModel
critic:
  hidden_dims:
  - 512
  - 256
  - 128
  activation: elu
  obs_normalization: true
  cnn_cfg:
    output_channels:
    - 16
    - 32
    - 32
    kernel_size:
    - 3
    - 3
    - 3
    stride:
    - 2
    - 2
    - 2
    activation: elu
    padding: none
    flatten: true
  distribution_cfg: null
  rnn_type: null
  rnn_hidden_dim: 256
  rnn_num_layers: 1
  class_name: CNNModel
algorithm:
  num_learning_epochs: 3
  num_mini_batches: 4
  learning_rate: 0.0003
  schedule: fixed
  gamma: 0.99
  lam: 0.95
  entropy_coef: 0.01
  desired_kl: 0.01
  max_grad_norm: 1.0
  value_loss_coef: 1.0
  use_clipped_value_loss: true
  clip_param: 0.2
  normalize_advantage_per_mini_batch: false
  optimizer: adam
  share_cnn_encoders: false
  class_name: PPO
