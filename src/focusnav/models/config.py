"""Sizes of the student networks (paper §IV) and the method switch for the baselines."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from focusnav.grid import BevGridCfg

Method = Literal["focusnav", "wgsca_only", "pgca", "gallant"]
METHODS: tuple[str, ...] = ("focusnav", "wgsca_only", "pgca", "gallant")


@dataclass
class StudentModelCfg:
  """The FocusNav student and its baselines; one ``method`` switch picks the variant.

  Defaults meet the onboard latency budget (``focusnav bench policy``): a whole step,
  voxelisation included, in a few ms on one CPU thread with onnxruntime.
  """

  method: Method = "focusnav"
  """focusnav (WGSCA + SASG), wgsca_only (gate fixed open), pgca (proprioception query
  over BEV patches) or gallant (pooled BEV features concatenated with S_p)."""
  proprio_dim: int = 93
  """Size of S_p; the student task derives it (G1: angular velocity 3, projected gravity
  3, joint positions 29, joint velocities 29, previous action 29)."""
  command_dim: int = 4
  """Size of c_t = [p_x, p_y, e_yaw, t_remaining]; g_n is its first two entries."""
  num_actions: int = 29
  grid: BevGridCfg = field(default_factory=BevGridCfg)
  """The BEV voxel grid; a student trained in a task takes the task's ``grid``."""
  vfe_channels: int = 8
  """Channels of the voxel feature encoding."""
  conv3d_channels: int = 16
  """Channels after the stride-2 3D convolution C_3D."""
  bev_channels: int = 32
  """C of F_bev."""
  traversability_skip: bool = False
  """The traversability decoder also reads the voxel features at the map's own
  resolution (the VFE grid's max over z, before the stride-2 convolution), for
  obstacles one or two cells wide. False: the decoder reads F_bev alone (the
  checkpoints made before this option)."""
  patch_centres: Literal["conv", "legacy"] = "conv"
  """Where the positional encoding puts each BEV patch: ``conv``, at the centre of
  the voxels the stride-2 3D convolution centres its cells on (``patch_centres``);
  ``legacy``, half a voxel further along x and y (the checkpoints made before,
  which keep the encoding they were trained with)."""
  patch: int = 2
  """F_bev cells per BEV patch side. F_bev is half the voxel grid: the default grid
  (5 m x 4 m at 0.125 m, 40 x 32 voxels) gives a 20 x 16 F_bev and, with 2, 10 x 8
  patches (``patch_grid``)."""
  d_model: int = 64
  """Width of tokens, waypoint latents and map embeddings m_k."""
  num_heads: int = 4
  ff_dim: int = 128
  encoder_layers: int = 1
  decoder_layers: int = 1
  num_waypoints: int = 5
  """N of eq. 8-12."""
  pe_wavelengths: tuple[float, float] = (1.0, 10.0)
  """Shortest and longest wavelength of the metric sinusoidal PE [m]; the shortest is
  twice the patch pitch, so neighbouring patches never alias."""
  wgsca_init_gain: float = 3.0
  """WGSCA's query/key projections start as gain x identity, which makes the attention
  of an untrained query already sit around its waypoint (test_models)."""
  gru_hidden: int = 128
  head: Literal["mlp", "prior"] = "mlp"
  """The action head after the GRU: ``mlp`` (Linear, ELU, Linear to the 29 joint
  targets, learned from scratch) or ``prior`` (the locomotion prior's network,
  driven by a latent velocity command the GRU's output gives:
  ``focusnav.models.prior_head``). Checkpoints made before the option are ``mlp``."""
  prior: Literal["fastsac", "ppo"] = "fastsac"
  """Which locomotion prior the ``prior`` head starts from."""
  steer: bool = False
  """A ``prior`` head adds a proportional steering law's command on c_t to its latent
  command before the bound (beyond the paper: ``focusnav.models.prior_head``), so
  the student starts by walking straight to its goal and learns the correction.
  Checkpoints made before the option have none."""
  steer_dock: float = 0.0
  """[m] Within this distance of the goal the steering law is the pilot's docking
  walk (straight at the goal, sideways and backward as well:
  ``focusnav.models.prior_head.docking_command``); 0: the proportional law to the
  end. Needs ``steer``. Checkpoints made before the option have 0."""
  action_scale: tuple[float, ...] | None = None
  """[num_actions] the env's joint-position action scale (target = default pose +
  scale x action): the ``prior`` head maps the prior's joint targets into the env's
  actions with it. The workflows take it from the env
  (``focusnav.locomotion.env_pilot.prior_action_scale``); unused by ``mlp``."""
  gate_hidden: int = 64
  gumbel_tau: float = 1.0
  """Temperature tau of eq. 11."""
  lambda_reg: float = 0.1
  """Weight of the latent-consistency term of eq. 9."""
  lambda_t: float = 1.0
  """lambda_1 of eq. 15 (traversability)."""
  lambda_p: float = 1.0
  """lambda_2 of eq. 15 (waypoints)."""
  lambda_g: float = 0.1
  """lambda_3 of eq. 15 (gate)."""

  def __post_init__(self) -> None:
    if self.patch_centres not in ("conv", "legacy"):
      raise ValueError(
        f"unknown patch_centres {self.patch_centres!r}; use 'conv' or 'legacy'"
      )
    if self.head not in ("mlp", "prior"):
      raise ValueError(f"unknown head {self.head!r}; use 'mlp' or 'prior'")
    if self.prior not in ("fastsac", "ppo"):
      raise ValueError(f"unknown prior {self.prior!r}; use 'fastsac' or 'ppo'")
    if self.steer and self.head != "prior":
      raise ValueError("steer needs the prior head (head='prior')")
    if self.steer_dock < 0.0 or (self.steer_dock > 0.0 and not self.steer):
      raise ValueError(f"steer_dock {self.steer_dock} needs steer and must be >= 0")
    if self.method not in METHODS:
      raise ValueError(f"unknown method {self.method!r}; use one of {METHODS}")
    if self.d_model % self.num_heads:
      raise ValueError(
        f"d_model {self.d_model} not divisible by {self.num_heads} heads"
      )
    if self.d_model % 4:
      raise ValueError("d_model must be a multiple of 4 (sin/cos of x and y in the PE)")
    _, h, w = self.grid.shape
    if h % (2 * self.patch) or w % (2 * self.patch):
      raise ValueError(f"grid {h} x {w} is not divisible into patches of {self.patch}")

  @property
  def bev_shape(self) -> tuple[int, int]:
    """(H, W) of F_bev: the voxel grid after the stride-2 3D convolution."""
    _, h, w = self.grid.shape
    return h // 2, w // 2

  @property
  def patch_grid(self) -> tuple[int, int]:
    """(rows along x, columns along y) of BEV patches (tokens)."""
    h, w = self.bev_shape
    return h // self.patch, w // self.patch

  @property
  def uses_waypoints(self) -> bool:
    return self.method in ("focusnav", "wgsca_only")

  @property
  def uses_gate(self) -> bool:
    return self.method == "focusnav"

  @property
  def patch_size_m(self) -> float:
    """Side of a BEV patch [m]."""
    return self.grid.xy_resolution * 2 * self.patch


def num_parameters(module) -> int:
  return sum(math.prod(p.shape) for p in module.parameters())


PERCEPTION_FORM = (
  "vfe_channels",
  "conv3d_channels",
  "bev_channels",
  "traversability_skip",
)
"""``StudentModelCfg`` fields that shape the pretrained perception's parameters: a
student initialised from a ``focusnav pretrain`` run (``--init``) or continuing a
distillation (``--resume``) takes that run's."""
