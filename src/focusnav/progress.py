"""Progress on the terminal for long work (tqdm)."""

from __future__ import annotations

from tqdm import tqdm


class CountBar:
  """A progress bar for a count that is reported (``update_to``), not incremented:
  done / total, rate and ETA. Use as a context manager."""

  def __init__(self, total: int, unit: str, desc: str = "[focusnav]") -> None:
    self._bar = tqdm(total=total, unit=f" {unit}", desc=desc, dynamic_ncols=True)

  def update_to(self, done: int, total: int | None = None) -> None:
    """Show ``done`` of ``total`` (the bar's total when None)."""
    if total is not None and total != self._bar.total:
      self._bar.total = total
    if done > self._bar.n:
      self._bar.update(done - self._bar.n)

  @property
  def n(self) -> int:
    """The count shown."""
    return int(self._bar.n)

  def close(self) -> None:
    self._bar.close()

  def __enter__(self) -> CountBar:
    return self

  def __exit__(self, *exc) -> None:
    self.close()
