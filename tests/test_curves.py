"""Learning curves read back from tensorboard event files."""

import pytest


def _plotted_axes(monkeypatch, run, out):
  """``plot_curves(run, out)``'s one figure's axes (a real PNG is written, > 5 kB)."""
  import matplotlib.pyplot as plt

  from focusnav.evaluation import curves

  figures = []
  real_subplots = plt.subplots

  def subplots(n, m, **kw):
    fig, axes = real_subplots(n, m, **kw)
    figures.append(axes)
    return fig, axes

  monkeypatch.setattr(plt, "subplots", subplots)
  png = curves.plot_curves(run, out)
  assert png.stat().st_size > 5_000
  (axes,) = figures
  return axes


def test_curves_read_what_was_logged_and_draw(tmp_path):
  from torch.utils.tensorboard import SummaryWriter

  from focusnav.evaluation.curves import plot_curves, read_scalars

  writer = SummaryWriter(str(tmp_path / "run"))
  for it in range(5):
    writer.add_scalar("Train/mean_reward", 2.0 * it, it)
    writer.add_scalar("Train/mean_episode_length", 10.0 + it, it)
  writer.close()
  data = read_scalars(tmp_path / "run")
  assert data["Train/mean_reward"] == ([0, 1, 2, 3, 4], [0.0, 2.0, 4.0, 6.0, 8.0])
  assert data["Train/mean_episode_length"][1][-1] == 14.0
  png = plot_curves(tmp_path / "run", tmp_path / "c.png")
  assert png.stat().st_size > 5_000
  with pytest.raises(FileNotFoundError, match="no tensorboard event files"):
    read_scalars(tmp_path / "empty")


def test_a_distillation_run_draws_the_terms_of_eq_15(tmp_path, monkeypatch):
  from torch.utils.tensorboard import SummaryWriter

  from focusnav.evaluation import curves

  writer = SummaryWriter(str(tmp_path / "run"))
  for it in range(4):
    for tag in ("Loss/behavior", "Loss/traversability", "Loss/gate"):
      writer.add_scalar(tag, 1.0 / (it + 1), it)
    writer.add_scalar("Train/mean_episode_length", 10.0 * it, it)
  writer.close()
  drawn = []
  real = curves.read_scalars
  monkeypatch.setattr(
    curves, "read_scalars", lambda d, t=None: drawn.append(t) or real(d, t)
  )
  import matplotlib.pyplot as plt

  panels = []
  real_subplots = plt.subplots
  monkeypatch.setattr(
    plt, "subplots", lambda n, m, **kw: panels.append(m) or real_subplots(n, m, **kw)
  )
  assert curves.plot_curves(tmp_path / "run", tmp_path / "d.png").stat().st_size > 5_000
  wanted = tuple(t for t, _ in (*curves.DISTILL_CURVES, *curves.DISTILL_PROGRESS))
  assert drawn[0] == wanted and len(drawn) == 1
  # L_bc, L_t, L_g and the episode length (no L_p and no success were logged).
  assert panels == [4]


def test_a_kickstarted_run_draws_its_schedule_and_rewards(tmp_path, monkeypatch):
  from torch.utils.tensorboard import SummaryWriter

  from focusnav.evaluation import curves

  writer = SummaryWriter(str(tmp_path / "run"))
  for it in range(6):
    writer.add_scalar("Loss/kickstart_weight", 0.0 if it < 3 else 1.0 - 0.2 * it, it)
    writer.add_scalar("Loss/warm_start_beta", max(0.0, 1.0 - 0.5 * it), it)
    writer.add_scalar("Loss/warm_start_bc" if it < 3 else "Loss/kickstart", 0.1, it)
    for term in ("task", "alive", "pose"):
      writer.add_scalar(f"Episode_Reward/{term}", float(it), it)
    writer.add_scalar("Train/mean_episode_length", 10.0 * it, it)
    writer.add_scalar("Metrics/goal/success", 0.1 * it, it)
  writer.close()
  axes = _plotted_axes(monkeypatch, tmp_path / "run", tmp_path / "k.png")
  titles = [ax.get_title() for ax in axes]
  # No terrain level was logged: five panels, the reward terms one line each.
  assert titles == [t for t, _, _ in curves.KICKSTART_PANELS if "terrain" not in t]
  assert len(axes[0].get_lines()) == 3
  weight = axes[3].get_lines()[0].get_ydata()
  assert list(weight) == pytest.approx([0.0, 0.0, 0.0, 0.4, 0.2, 0.0], abs=1e-6)


def test_an_oracle_run_draws_success_traverse_and_the_bias(tmp_path, monkeypatch):
  """A plain PPO oracle run that logs the goal metrics: ORACLE_PANELS, the ones
  logged (no terrain level here), the bias scale's values as logged."""
  from torch.utils.tensorboard import SummaryWriter

  from focusnav.evaluation import curves

  writer = SummaryWriter(str(tmp_path / "run"))
  for it in range(5):
    writer.add_scalar("Train/mean_reward", float(it), it)
    writer.add_scalar("Metrics/goal/success", 0.1 * it, it)
    writer.add_scalar("Metrics/goal/traverse_rate", 0.2 * it, it)
    writer.add_scalar("Curriculum/velocity_bias/scale", 1.0 - 0.25 * it, it)
    for term in ("task", "stall"):
      writer.add_scalar(f"Episode_Reward/{term}", float(it), it)
    writer.add_scalar("Episode_Termination/no_moving", 0.5, it)
    writer.add_scalar("Policy/mean_std", 0.07 + 0.01 * it, it)
  writer.close()
  axes = _plotted_axes(monkeypatch, tmp_path / "run", tmp_path / "o.png")
  titles = [ax.get_title() for ax in axes]
  assert titles == [t for t, _, _ in curves.ORACLE_PANELS if "terrain" not in t]
  std = axes[titles.index("action noise std (PPO's Gaussian)")].get_lines()[0]
  assert list(std.get_ydata()) == pytest.approx([0.07, 0.08, 0.09, 0.10, 0.11])
  bias = axes[titles.index("exploration bias scale")].get_lines()[0].get_ydata()
  assert list(bias) == pytest.approx([1.0, 0.75, 0.5, 0.25, 0.0])


def test_a_resumed_run_replaces_the_steps_it_redid(tmp_path):
  import time

  from torch.utils.tensorboard import SummaryWriter

  from focusnav.evaluation.curves import read_scalars

  first = SummaryWriter(str(tmp_path / "run" / "a"))
  for it in range(6):
    first.add_scalar("Train/mean_reward", float(it), it)
  first.close()
  time.sleep(1.1)  # the event file's name holds its start in seconds
  resumed = SummaryWriter(str(tmp_path / "run" / "b"))  # from the checkpoint of it 3
  for it in range(3, 5):
    resumed.add_scalar("Train/mean_reward", 10.0 * it, it)
  resumed.close()
  steps, values = read_scalars(tmp_path / "run")["Train/mean_reward"]
  assert steps == [0, 1, 2, 3, 4] and values == [0.0, 1.0, 2.0, 30.0, 40.0]


def test_the_curves_verb_takes_out_as_a_flag_or_a_word(tmp_path, capsys):
  from torch.utils.tensorboard import SummaryWriter

  from focusnav.cli import curves_main

  writer = SummaryWriter(str(tmp_path / "run"))
  writer.add_scalar("Train/mean_reward", 1.0, 0)
  writer.close()
  curves_main([str(tmp_path / "run"), "--out", str(tmp_path / "a.png")])
  curves_main([str(tmp_path / "run"), str(tmp_path / "b.png")])
  assert (tmp_path / "a.png").is_file() and (tmp_path / "b.png").is_file()
  for bad in ([str(tmp_path / "run"), "--dpi", "3"], [str(tmp_path / "run"), "--out"]):
    with pytest.raises(SystemExit) as exc:
      curves_main(bad)
    assert exc.value.code == 2
  assert not list(tmp_path.glob("-*"))  # no file named after a flag
