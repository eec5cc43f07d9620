warm_start_iterations: 80
warm_start_beta:
- 1.0
- 0.0
warm_start_beta_iterations: 50
warm_start_epochs: 4
warm_start_mini_batches: 8
warm_start_learning_rate: 0.001
replay_iterations: 8
critic_iterations: 10
weight: 1.0
decay_iterations: 300
ppo_learning_rate: 0.0001
init_std: 0.05
seed: 0
