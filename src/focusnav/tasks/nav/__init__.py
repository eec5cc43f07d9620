"""Navigation tasks: GuideOracle (privileged PPO teacher) and the student's view."""

from mjlab.tasks.registry import list_tasks, register_mjlab_task

from focusnav.learning.runner import OracleRunner
from focusnav.tasks.nav.env_cfgs import oracle_env_cfg, student_env_cfg
from focusnav.tasks.nav.rl_cfg import (
  oracle_ppo_runner_cfg,
  teacher_in_student_world_runner_cfg,
)

ORACLE_FLAT = "FocusNav-Oracle-Flat-Unitree-G1"
ORACLE_ROUGH = "FocusNav-Oracle-Rough-Unitree-G1"
ORACLE_CROWD = "FocusNav-Oracle-Crowd-Unitree-G1"
"""The rough world plus a column of crowd tiles (8-16 people each)."""
STUDENT_ROUGH = "FocusNav-Student-Rough-Unitree-G1"

TASKS = {
  ORACLE_FLAT: dict(terrain="flat", num_obstacles=4),
  ORACLE_ROUGH: dict(terrain="rough", num_obstacles=4),
  ORACLE_CROWD: dict(terrain="rough", num_obstacles=4, crowd=True),
}

for _task_id, _kw in TASKS.items():
  if _task_id not in list_tasks():
    for _suffix, _play in (("", False), ("-Play", True)):
      register_mjlab_task(
        task_id=_task_id + _suffix,
        env_cfg=oracle_env_cfg(**_kw, play=_play),
        play_env_cfg=oracle_env_cfg(**_kw, play=True),
        rl_cfg=oracle_ppo_runner_cfg(),
        runner_cls=OracleRunner,
      )

if STUDENT_ROUGH not in list_tasks():
  for _suffix, _play in (("", False), ("-Play", True)):
    register_mjlab_task(
      task_id=STUDENT_ROUGH + _suffix,
      env_cfg=student_env_cfg("rough", play=_play),
      play_env_cfg=student_env_cfg("rough", play=True),
      rl_cfg=teacher_in_student_world_runner_cfg(),
      runner_cls=OracleRunner,
    )
