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

PILOT_VERSION = 2
"""The pilot's behaviour, recorded with every checkpoint that learned from it and
every evaluation record of it (``pilot_version``), so that students of an older
pilot are not taken for students of this one:

1. the command fan (with its space-time layer from 2026-12-24 on): every
   checkpoint and record without the key;
2. walking every way: the docking walk onto the goal and the walk back to a path
   behind while turning (``focusnav.locomotion.pilot``'s ``dock_command``,
   ``holonomic_command``).

Raise it with every change of what the pilot does."""


def pilot_version_of(data) -> int | None:
  """The pilot version a checkpoint's content ``data`` (a distillation or gait
  checkpoint's dict) learned from, 1 where it predates the key; None where its
  teacher is not the pilot (an oracle) or ``data`` is not a dict."""
  if not isinstance(data, dict):
    return None
  if PILOT_TEACHER not in (data.get("teacher_kind"), data.get("teacher")):
    return None
  return int(data.get("pilot_version", 1))


class PilotTeacher(nn.Module):
  """rsl_rl's model interface over the pilot (no parameters, nothing to train)."""

  is_recurrent = False
  kind = PILOT_TEACHER
  """What the distillation runner records as the run's teacher."""
  version = PILOT_VERSION
  """Which pilot (``PILOT_VERSION``), recorded with it."""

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
