"""The pilot as the frozen teacher of ``focusnav distill --teacher pilot``.

rsl_rl's distillation asks its teacher for an action per observation. The pilot
(``focusnav.locomotion.env_pilot.PilotPolicy``) reads privileged state from the env,
never the observation groups, so this wrapper binds it to the env and ignores the
observation it is given; the student still reads only its own group.

DAgger executes the student's action in a share of the envs. The prior's observation
holds its previous raw output; it is set to the action that was executed, so that
the teacher labels the state the robot is really in (the executed joint targets)
rather than the one its own action would have led to.
"""

from __future__ import annotations

import torch
from torch import nn

PILOT_TEACHER = "pilot"
"""The ``--teacher`` value that selects the pilot."""


class PilotTeacher(nn.Module):
  """rsl_rl's model interface over the pilot (no parameters, nothing to train)."""

  is_recurrent = False
  kind = PILOT_TEACHER
  """What the distillation runner records as the run's teacher."""

  def __init__(self, env) -> None:
    super().__init__()
    from focusnav.locomotion.env_pilot import PilotPolicy

    self.pilot = PilotPolicy()
    self.pilot.bind(env)

  def forward(self, obs, masks=None, hidden_state=None, stochastic_output=False):
    del obs, masks, hidden_state, stochastic_output  # privileged state, from the env
    with torch.no_grad():
      return self.pilot.act(None)

  @property
  def last_command(self) -> torch.Tensor | None:
    """[B, 3] the (v_x, v_y, w_z) the pilot issued for its last actions (L_cmd's
    target, ``focusnav distill --lambda-cmd``)."""
    return self.pilot.last_command

  def executed(self, actions: torch.Tensor) -> None:
    """The env actions [B, A] that were executed this step (DAgger's mix): the
    prior's next observation holds them as its previous output."""
    if self.pilot.driver is not None:
      self.pilot.driver.executed(actions)

  def reset(self, dones=None, hidden_state=None) -> None:
    del hidden_state
    if dones is not None:
      self.pilot.reset(dones.bool())

  def get_hidden_state(self):
    return None

  def detach_hidden_state(self, dones=None) -> None:
    del dones

  def update_normalization(self, obs) -> None:
    del obs
