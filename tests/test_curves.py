"""Learning curves read back from tensorboard event files."""

import pytest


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
