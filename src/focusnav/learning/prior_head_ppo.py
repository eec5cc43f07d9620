"""PPO for a GuideOracle whose actor's action head is the locomotion prior.

``PriorHeadActor`` is rsl_rl's ``CNNModel`` (a CNN over the maps, an MLP over its
features and the actor's 1D observation: proprioception and c_t) whose MLP says
what to put in the prior's command slots; the prior's network, frozen, says how:

    z_t = m_t + n_t,  m_t = MLP([obs, CNN(maps)])             pre-bound command [3]
    n_t = rho n_{t-1} + sigma e_t,  e_t ~ N(0, 1)             correlated noise
    u_t = lo + (hi - lo) (tanh(z_t) + 1) / 2                  (v_x, v_y, w_z)
    a_t = ACTION_SCALE x prior(o(S_p, u_t, clock_t)) / s      env actions [29]

(``focusnav.models.prior_head.drive_prior``). PPO's Gaussian is over z_t, the
command, not over the 29 joint targets: exploring means walking somewhere else, not
shaking the joints of a gait that only walks where it is told. The env still gets
the 29 joint targets (the prior is part of the actor). The noise is correlated over
time (rho = exp(-dt / tau), tau = 0.5 s: ``NOISE_TIME``): white noise at 50 Hz
averages out in the gait, and the robot hardly leaves its start. Given the last
step's noise n_{t-1}, the draw is Gaussian, N(m_t + rho n_{t-1}, sigma): PPO's
policy per step, with n_{t-1} part of what it conditions on. PPO then starts from a
robot that walks and steers and learns where to go. The MLP's last layer starts at 0.1 x
its initialisation with a zero bias, so z_0's mean is near zero: the mean policy
first follows the steering law (or stands without it), and the noise (a stationary
std of 0.25 at the start, ``INIT_STD``) walks it around.

The draw z_t, the noise before it and the prior's gait clock are the state PPO
must see again at its update. They live in the algorithm (``PriorClockPPO``) and
travel with each step's observation (``SAMPLE_KEY``, ``NOISE_KEY``, ``CLOCK_KEY``),
as the kickstart's teacher actions do.
PPO's update then evaluates each stored draw's log-probability under the current
command distribution, and rsl_rl's feedforward PPO stays as it is. Outside
training (``play``, ``evaluate``) the actor uses the mean command and keeps its own
clock, advanced by each forward and zeroed by ``reset(dones)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from rsl_rl.algorithms import PPO
from rsl_rl.models import CNNModel
from tensordict import TensorDict

from focusnav.models.prior_head import (
  CLOCK_DIM,
  COMMAND_RANGE,
  PROPRIO_LAYOUT,
  bounded_command,
  drive_prior,
  steering_command,
  unbound_command,
)

CLOCK_KEY = "prior_clock"
"""Observation key of the prior's clock before the step [B, 3] (phase - (0, pi),
standing), stored with each transition; no observation group of the env has it."""
NOISE_KEY = "prior_command_noise"
"""Observation key of the command noise of the step before [B, 3] (z - mean),
stored with each transition: the step's draw is Gaussian around mean + rho x it."""
SAMPLE_KEY = "prior_command_draw"
"""Observation key of the step's draw z_t [B, 3] (the pre-bound command), stored
with each transition: PPO's update scores it."""

ACTOR_CLASS = "focusnav.learning.prior_head_ppo:PriorHeadActor"
ALGORITHM_CLASS = "focusnav.learning.prior_head_ppo:PriorClockPPO"
INIT_STD = 0.25
"""Initial stationary noise of a prior-head actor's pre-bound command z_t (u =
tanh(z) on the prior's +-1 ranges: one sigma is about +-0.25 m/s or rad/s around
the steering law's command; 0.5 drowned the law's arrivals, docs/kickstart.md)."""
NOISE_TIME = 0.5
"""[s] Correlation time tau of the command noise: rho = exp(-dt / tau) per step."""
POLICY_DT = 0.02
"""[s] The env step the correlation is counted in."""


def noise_rho(tau: float, dt: float = POLICY_DT) -> float:
  """rho = exp(-dt / tau): the share of the noise a step keeps (0 for tau <= 0:
  white noise)."""
  return math.exp(-dt / tau) if tau > 0 else 0.0


class PriorHeadActor(CNNModel):
  """rsl_rl ``CNNModel`` with the prior as its action head (module docstring).

  Args (beyond ``CNNModel``'s):
    action_scale: [29] the env's joint-position action scale s.
    proprio_slices: {S_p term: (start, size)} in the 1D actor observation (the
      first 1D group), for every term of ``PROPRIO_LAYOUT``.
    prior: Which installed prior's weights the head holds (``fastsac``, ``ppo``).
    train_prior: Let PPO update the prior's network too (default frozen).
    noise_time: tau of the command noise [s] (0: white noise).
    command_slice: (start, 4) of c_t in the 1D actor observation: the learned
      command is then added (before the bound) to ``steering_command``'s, so PPO
      starts from a robot that walks to its goal in a straight line; None: no
      steering law.
  """

  def __init__(
    self,
    obs: TensorDict,
    obs_groups: dict[str, list[str]],
    obs_set: str,
    output_dim: int,
    hidden_dims: Sequence[int] = (512, 256, 128),
    activation: str = "elu",
    obs_normalization: bool = False,
    distribution_cfg: dict | None = None,
    cnn_cfg: dict | None = None,
    cnns=None,
    *,
    action_scale: Sequence[float],
    proprio_slices: dict[str, Sequence[int]],
    prior: str = "fastsac",
    train_prior: bool = False,
    noise_time: float = NOISE_TIME,
    command_slice: Sequence[int] | None = None,
  ) -> None:
    from focusnav.models.prior_net import ACT_DIM, PriorNetwork
    from focusnav.prior_contract import locate_prior

    if output_dim != ACT_DIM or len(action_scale) != ACT_DIM:
      raise ValueError(
        f"the prior head drives {ACT_DIM} joints; this env has {output_dim} actions "
        f"and an action scale of {len(action_scale)}"
      )
    missing = [name for name, _ in PROPRIO_LAYOUT if name not in proprio_slices]
    if missing:
      raise ValueError(f"the actor's observation has no {missing} for the prior head")
    for name, n in PROPRIO_LAYOUT:
      if int(proprio_slices[name][1]) != n:
        raise ValueError(
          f"the prior head reads {n} values of {name!r}, the actor has "
          f"{proprio_slices[name][1]} (an observation history?)"
        )
    super().__init__(  # the MLP and the Gaussian are over the 3 command slots
      obs,
      obs_groups,
      obs_set,
      3,
      tuple(hidden_dims),
      activation,
      obs_normalization,
      distribution_cfg,
      cnn_cfg,
      cnns,
    )
    last = [m for m in self.mlp.modules() if isinstance(m, torch.nn.Linear)][-1]
    with torch.no_grad():  # z_0's mean near zero: the mean policy stands
      last.weight.mul_(0.1)
      last.bias.zero_()
    self.prior = PriorNetwork.from_onnx(locate_prior(prior), prior)
    self.prior.requires_grad_(train_prior)
    self.prior_name = prior
    self.rho = noise_rho(noise_time)
    """Share of the command noise a step keeps."""
    self.command_slice = (
      None if command_slice is None else tuple(map(int, command_slice))
    )
    rng = torch.tensor(COMMAND_RANGE, dtype=torch.float32)
    self.register_buffer("command_lo", rng[:, 0].clone())
    self.register_buffer("command_hi", rng[:, 1].clone())
    self.register_buffer(
      "action_scale", torch.tensor(list(action_scale), dtype=torch.float32)
    )
    self.proprio_slices = {k: (int(v[0]), int(v[1])) for k, v in proprio_slices.items()}
    self.last_command: torch.Tensor | None = None
    """[B, 3] u_t of the last forward."""
    self.last_draw: torch.Tensor | None = None
    """[B, 3] z_t of the last stochastic forward."""
    self.last_mean: torch.Tensor | None = None
    """[B, 3] the MLP's mean command (pre-bound) of the last stochastic forward."""
    self.next_clock: torch.Tensor | None = None
    """[B, 3] the clock after the last forward's step."""
    self.clock: torch.Tensor | None = None
    """[B, 3] the clock of inference (observations without ``CLOCK_KEY``)."""

  def forward(self, obs, masks=None, hidden_state=None, stochastic_output=False):
    """Env actions [B, 29]: the prior driven by the mean command, or with
    ``stochastic_output`` by a draw z_t ~ N(mean + rho x noise_{t-1}, sigma) (the
    stored draw when ``obs`` has ``SAMPLE_KEY``: PPO's update, which reads only the
    distribution; the prior is then not run and zeros are returned)."""
    keys = obs.keys()
    z = self.mlp(self.get_latent(obs, masks, hidden_state))
    if stochastic_output:
      self.last_mean = z.detach()
      if NOISE_KEY in keys:
        z = z + self.rho * obs[NOISE_KEY]
      self.distribution.update(z)
      if SAMPLE_KEY in keys:
        self.last_draw = obs[SAMPLE_KEY]
        return z.new_zeros(z.shape[0], len(self.action_scale))
      z = self.distribution.sample()
      self.last_draw = z.detach()
    flat = obs[self.obs_groups[0]]
    if self.command_slice is not None:
      a, n = self.command_slice
      base = steering_command(flat[:, a : a + n])
      z = z + unbound_command(base, self.command_lo, self.command_hi)
    u = bounded_command(z, self.command_lo, self.command_hi)
    proprio = {k: flat[:, a : a + n] for k, (a, n) in self.proprio_slices.items()}
    if CLOCK_KEY in keys:
      clock = obs[CLOCK_KEY]
    else:
      if self.clock is None or self.clock.shape[0] != u.shape[0]:
        self.clock = u.new_zeros(u.shape[0], CLOCK_DIM)
      clock = self.clock
    actions, nxt = drive_prior(self.prior, self.action_scale, proprio, u, clock)
    self.last_command, self.next_clock = u, nxt
    if CLOCK_KEY not in keys:
      self.clock = nxt
    return actions

  def get_output_log_prob(self, outputs: torch.Tensor) -> torch.Tensor:
    """Log-probability of the last forward's draw z_t (not of ``outputs``, the
    env actions, which are a deterministic function of it)."""
    del outputs
    return self.distribution.log_prob(self.last_draw)

  def reset(self, dones=None, hidden_state=None) -> None:
    """Zero the inference clock of finished envs (all if None): the prior's reset."""
    if self.clock is None:
      return
    if dones is None:
      self.clock = None
    else:
      self.clock = self.clock * (~dones.bool()).to(self.clock.dtype)[:, None]

  def as_jit(self):
    raise NotImplementedError("export of a prior-head oracle is not built yet")

  def as_onnx(self, verbose: bool = False):
    raise NotImplementedError("export of a prior-head oracle is not built yet")


class PriorClockPPO(PPO):
  """rsl_rl's PPO with the prior head's clock carried beside the roll-out (module
  docstring): the clock goes into each step's observation before the actor acts,
  advances with the action's latent command and is zeroed for finished envs."""

  clock: torch.Tensor | None = None
  noise: torch.Tensor | None = None
  """[B, 3] the command noise of the last step (draw - mean), zeroed at resets."""

  def act(self, obs: TensorDict) -> torch.Tensor:
    n = obs.batch_size[0]
    if self.clock is None or self.clock.shape[0] != n:
      self.clock = torch.zeros(n, CLOCK_DIM, device=self.device)
      self.noise = torch.zeros(n, 3, device=self.device)
    obs = obs.copy()
    obs[CLOCK_KEY] = self.clock
    obs[NOISE_KEY] = self.noise
    actions = super().act(obs)
    actor = getattr(self, "_raw_actor", self.actor)
    obs[SAMPLE_KEY] = actor.last_draw  # the stored transition is this TensorDict
    self.clock = actor.next_clock.detach()
    self.noise = (actor.last_draw - actor.last_mean).detach()
    return actions

  def process_env_step(self, obs, rewards, dones, extras) -> None:
    super().process_env_step(obs, rewards, dones, extras)
    keep = (~dones.bool()).to(self.clock.dtype)[:, None]
    self.clock = self.clock * keep
    self.noise = self.noise * keep

  def compute_returns(self, obs: TensorDict) -> None:
    obs = obs.copy()
    obs[CLOCK_KEY] = self.clock
    obs[NOISE_KEY] = self.noise
    super().compute_returns(obs)

  @staticmethod
  def construct_algorithm(
    obs: TensorDict, env, cfg: dict, device: str
  ) -> PriorClockPPO:
    """PPO's construction with room for ``CLOCK_KEY`` in the stored observations."""
    obs = obs.copy()
    obs[CLOCK_KEY] = torch.zeros(obs.batch_size[0], CLOCK_DIM, device=obs.device)
    obs[SAMPLE_KEY] = torch.zeros(obs.batch_size[0], 3, device=obs.device)
    obs[NOISE_KEY] = torch.zeros(obs.batch_size[0], 3, device=obs.device)
    alg = PPO.construct_algorithm(obs, env, cfg, device)
    if not isinstance(alg, PriorClockPPO):
      raise TypeError(f"{type(alg).__name__} is not PriorClockPPO")
    if not isinstance(alg.actor, PriorHeadActor):
      raise TypeError(
        f"PriorClockPPO needs a PriorHeadActor, got {type(alg.actor).__name__}"
      )
    return alg


def proprio_slices_of(env, group: str = "actor") -> dict[str, tuple[int, int]]:
  """{term: (start, size)} of the S_p terms in the env's 1D observation ``group``."""
  manager = env.unwrapped.observation_manager
  names = manager.active_terms[group]
  dims = manager.group_obs_term_dim[group]
  out, start = {}, 0
  for name, dim in zip(names, dims, strict=True):
    size = int(torch.tensor(dim).prod())
    out[name] = (start, size)
    start += size
  return {name: out[name] for name, _ in PROPRIO_LAYOUT if name in out}


def command_slice_of(env, group: str = "actor") -> tuple[int, int]:
  """(start, size) of c_t (the ``command`` term) in the env's 1D ``group``."""
  manager = env.unwrapped.observation_manager
  start = 0
  for name, dim in zip(
    manager.active_terms[group], manager.group_obs_term_dim[group], strict=True
  ):
    size = int(torch.tensor(dim).prod())
    if name == "command":
      return (start, size)
    start += size
  raise ValueError(f"observation group {group!r} has no 'command' term")


HEAD_INFO = "actor_head"
"""Checkpoint ``infos`` key of a prior-head oracle: what ``prior_head_agent`` needs
to build its actor again (``head``, ``prior``, ``action_scale``, ``proprio_slices``)
and holosoma's notice."""


def check_noise_bound(init_std: float, max_std: float) -> None:
  """Refuse a bound on the stationary std below the std the noise starts at."""
  if max_std < init_std:
    raise ValueError(f"the noise bound {max_std} is below the initial std {init_std}")


def prior_head_agent(
  agent: dict,
  action_scale: Sequence[float],
  proprio_slices: dict[str, Sequence[int]],
  prior: str = "fastsac",
  init_std: float = INIT_STD,
  noise_time: float = NOISE_TIME,
  command_slice: Sequence[int] | None = None,
  max_std: float | None = None,
) -> dict:
  """The PPO runner config ``agent`` (a plain dict, as rsl_rl reads it) with the
  actor a ``PriorHeadActor`` and the algorithm ``PriorClockPPO``; ``init_std`` is
  the command noise's stationary std, ``noise_time`` its correlation time [s].

  ``max_std`` bounds that stationary std (rsl_rl's ``std_range`` clamps the
  Gaussian's, the innovation, at ``max_std x sqrt(1 - rho^2)``); None leaves it
  unbounded. Under PPO's entropy bonus the noise otherwise grows (in the second
  CPU oracle run, from 0.25 to 0.79 in 240 updates: docs/kickstart.md)."""
  import copy

  agent = copy.deepcopy(agent)
  actor = agent["actor"]
  actor["class_name"] = ACTOR_CLASS
  actor["action_scale"] = [float(v) for v in action_scale]
  actor["proprio_slices"] = {
    k: [int(a), int(n)] for k, (a, n) in proprio_slices.items()
  }
  actor["prior"] = prior
  actor["noise_time"] = float(noise_time)
  actor["command_slice"] = (
    None if command_slice is None else [int(v) for v in command_slice]
  )
  distribution = dict(actor.get("distribution_cfg") or {})
  # The Gaussian's std is the noise's innovation: stationary std x sqrt(1 - rho^2).
  innovation = math.sqrt(1.0 - noise_rho(noise_time) ** 2)
  distribution["init_std"] = float(init_std) * innovation
  if max_std is not None:
    check_noise_bound(init_std, max_std)
    distribution["std_range"] = [1e-6, float(max_std) * innovation]
  actor["distribution_cfg"] = distribution
  for key in ("rnn_type", "rnn_hidden_dim", "rnn_num_layers"):
    actor.pop(key, None)
  agent["algorithm"]["class_name"] = ALGORITHM_CLASS
  return agent


def agent_as_saved(agent: dict, head: dict | None) -> dict:
  """The runner config ``agent`` (a plain dict) that rebuilds the actor a checkpoint
  holds: unchanged for an mlp actor (``head`` None), else with the prior head of its
  ``HEAD_INFO`` ``head`` (``saved_head``)."""
  if head is None:
    return agent
  return prior_head_agent(
    agent,
    head["action_scale"],
    head["proprio_slices"],
    head["prior"],
    command_slice=head.get("command_slice"),
  )


def head_info(actor) -> dict | None:
  """``HEAD_INFO`` of a prior-head actor (None for any other actor)."""
  from focusnav.models.prior_head import NOTICE

  if not isinstance(actor, PriorHeadActor):
    return None
  return {
    "head": "prior",
    "prior": actor.prior_name,
    "action_scale": [float(v) for v in actor.action_scale.cpu()],
    "proprio_slices": {k: list(v) for k, v in actor.proprio_slices.items()},
    "noise_rho": actor.rho,
    "command_slice": None if actor.command_slice is None else list(actor.command_slice),
    "notice": NOTICE,
  }


def saved_head(path_or_data) -> dict | None:
  """``HEAD_INFO`` of a ``focusnav train`` checkpoint (a path or its loaded dict);
  None for an mlp actor."""
  from focusnav.learning.checkpoint import load_checkpoint

  data = (
    path_or_data if isinstance(path_or_data, dict) else load_checkpoint(path_or_data)
  )
  return (data.get("infos") or {}).get(HEAD_INFO)


def refuse_prior_head(path, what: str) -> None:
  """Raise ``NotImplementedError`` naming ``what`` if checkpoint ``path`` holds a
  prior-head actor (export and distillation read only the mlp actor so far)."""
  if saved_head(path) is not None:
    raise NotImplementedError(
      f"{path} is a prior-head oracle (--head prior); {what} of one is not built yet"
    )
