"""PPO config of the GuideOracle teacher: a small CNN over (I_e, I_t) plus an MLP."""

from __future__ import annotations

from mjlab.rl import RslRlModelCfg, RslRlOnPolicyRunnerCfg, RslRlPpoAlgorithmCfg

MAP_CNN = {
  "output_channels": (16, 32, 32),
  "kernel_size": (3, 3, 3),
  "stride": (2, 2, 2),
  "activation": "elu",
  "padding": "none",
  "flatten": True,
}
"""2 x 40 x 32 maps (the default grid) -> 32 x 4 x 3 features (rsl_rl ``CNN``)."""


def _map_model(distribution_cfg: dict | None) -> RslRlModelCfg:
  """CNN over the maps + MLP; stochastic (actor) when given a distribution config."""
  return RslRlModelCfg(
    class_name="CNNModel",
    hidden_dims=(512, 256, 128),
    activation="elu",
    obs_normalization=True,
    cnn_cfg=dict(MAP_CNN),
    distribution_cfg=distribution_cfg,
  )


def oracle_ppo_runner_cfg() -> RslRlOnPolicyRunnerCfg:
  """PPO sized for a GPU: 4096 envs x 24 steps per iteration."""
  return RslRlOnPolicyRunnerCfg(
    actor=_map_model(
      distribution_cfg={
        "class_name": "GaussianDistribution",
        "init_std": 1.0,
        "std_type": "scalar",
      }
    ),
    critic=_map_model(distribution_cfg=None),
    algorithm=RslRlPpoAlgorithmCfg(
      value_loss_coef=1.0,
      use_clipped_value_loss=True,
      clip_param=0.2,
      entropy_coef=0.01,
      num_learning_epochs=5,
      num_mini_batches=4,
      learning_rate=1.0e-3,
      schedule="adaptive",
      gamma=0.99,
      lam=0.95,
      desired_kl=0.01,
      max_grad_norm=1.0,
    ),
    obs_groups={"actor": ("actor", "maps"), "critic": ("critic", "maps")},
    experiment_name="focusnav_oracle",
    logger="tensorboard",
    save_interval=50,
    num_steps_per_env=24,
    max_iterations=30_000,
  )


def teacher_in_student_world_runner_cfg() -> RslRlOnPolicyRunnerCfg:
  """The oracle's PPO config on the student task, where the oracle's actor group is
  called ``teacher``: ``train`` / ``play`` run the teacher with the student's sensors
  live (the observations a distillation collects)."""
  cfg = oracle_ppo_runner_cfg()
  cfg.obs_groups = {"actor": ("teacher", "maps"), "critic": ("critic", "maps")}
  return cfg


def cpu_smoke(
  cfg: RslRlOnPolicyRunnerCfg, iterations: int = 3
) -> RslRlOnPolicyRunnerCfg:
  """CPU smoke preset: a few short iterations (checks the pipeline, learns nothing).

  Caps ``max_iterations`` at ``iterations`` and sets ``num_steps_per_env 8``,
  ``num_learning_epochs 1``, ``num_mini_batches 1``, ``save_interval 1``.
  """
  cfg.max_iterations = min(cfg.max_iterations, iterations)
  cfg.num_steps_per_env = 8
  cfg.algorithm.num_learning_epochs = 1
  cfg.algorithm.num_mini_batches = 1
  cfg.save_interval = 1
  return cfg


def student_distillation_cfg(
  method: str = "focusnav",
  num_steps_per_env: int = 24,
  max_iterations: int = 2000,
  beta_start: float = 0.5,
  beta_decay: float = 0.95,
  beta_min: float = 0.0,
  gradient_length: int = 15,
  learning_rate: float = 3e-4,
  model_overrides: dict | None = None,
  num_learning_epochs: int = 1,
  freeze_perception: bool = False,
  replay_rollouts: int = 0,
  freeze_waypoints: bool = False,
  rollouts_per_batch: int = 1,
  lambda_cmd: float = 0.0,
) -> dict:
  """rsl_rl runner config (a plain dict) of DAgger from the oracle to a student.

  The teacher is the oracle's PPO actor (same model config), reading the student
  task's ``teacher`` and ``maps`` groups; the student reads ``student``; the labels
  come from ``ground_truth`` stored with the roll-out.
  """
  from dataclasses import asdict

  from focusnav.models.checkpoint import cfg_to_dict
  from focusnav.models.config import StudentModelCfg
  from focusnav.tasks.nav.env_cfgs import PROPRIO_TERMS

  actor = asdict(oracle_ppo_runner_cfg().actor)
  teacher = {k: v for k, v in actor.items() if v is not None}
  teacher.pop("rnn_type", None), teacher.pop("rnn_hidden_dim", None)
  teacher.pop("rnn_num_layers", None)
  model = StudentModelCfg(method=method, **(model_overrides or {}))
  return {
    "seed": 42,
    "device": "cpu",
    "num_steps_per_env": num_steps_per_env,
    "max_iterations": max_iterations,
    "save_interval": 50,
    "experiment_name": f"focusnav_distill_{method}",
    "run_name": "",
    "logger": "tensorboard",
    "obs_groups": {"student": ["student"], "teacher": ["teacher", "maps"]},
    "student": {
      "class_name": "focusnav.learning.distillation:StudentModel",
      "model_cfg": cfg_to_dict(model),
      "proprio_terms": PROPRIO_TERMS,
    },
    "teacher": teacher,
    "algorithm": {
      "class_name": "focusnav.learning.distillation:StudentDistillation",
      "num_learning_epochs": num_learning_epochs,
      "gradient_length": gradient_length,
      "learning_rate": learning_rate,
      "max_grad_norm": 1.0,
      "loss_type": "mse",
      "beta_start": beta_start,
      "beta_decay": beta_decay,
      "beta_min": beta_min,
      "freeze_perception": freeze_perception,
      "replay_rollouts": replay_rollouts,
      "freeze_waypoints": freeze_waypoints,
      "rollouts_per_batch": rollouts_per_batch,
      "lambda_cmd": lambda_cmd,
    },
    "check_for_nan": True,
    "upload_model": False,
  }
