"""Which episode each env runs, and the world each episode gets (pure, no simulator).

An evaluation of ``N`` episodes on ``E`` envs gives every env its own quota of
``ceil(N / E)`` episode indices (env ``e`` runs ``e * q, e * q + 1, ...``), so short,
failed episodes cannot crowd out long ones. The world of episode ``j`` (its terrain
tile and the seed of every random draw at its reset: start, goal, obstacle motions)
depends on the evaluation seed and ``j`` only, never on the env that runs it or on
the policy, so every method meets the same episodes and the result does not depend
on how many envs run in parallel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

SEED_STRIDE = 1_000_003
"""Episode seeds are ``seed * SEED_STRIDE + j`` (a prime, so seeds never collide for
fewer episodes than that)."""
SPARE_OFFSET = 500_000
"""Episodes past an env's quota (run only because the env cannot pause) draw from
``seed * SEED_STRIDE + SPARE_OFFSET + ...``: never a counted episode's seed."""


@dataclass
class EpisodePlan:
  """The episodes of one (policy, scenario, evaluation seed) on ``num_envs`` envs."""

  seed: int
  """Evaluation seed."""
  num_episodes: int
  """Episodes counted (N)."""
  num_envs: int
  """Parallel envs (E)."""
  num_tiles: int
  """Terrain tiles of the scenario's world (rows * cols)."""
  skip: frozenset[int] = field(default_factory=frozenset)
  """Episode indices already recorded (a resumed evaluation runs the others)."""

  def __post_init__(self) -> None:
    if self.num_episodes < 1 or self.num_envs < 1 or self.num_tiles < 1:
      raise ValueError(
        f"episodes ({self.num_episodes}), envs ({self.num_envs}) and tiles "
        f"({self.num_tiles}) must be positive"
      )
    rng = np.random.default_rng(self.seed)
    self._tiles = rng.permutation(self.num_tiles)
    self._queues = [
      [j for j in self.env_episodes(e) if j not in self.skip]
      for e in range(self.num_envs)
    ]
    self._spares = [0] * self.num_envs

  @property
  def quota(self) -> int:
    """Episode indices per env: ceil(N / E)."""
    return math.ceil(self.num_episodes / self.num_envs)

  def env_episodes(self, env: int) -> list[int]:
    """Episode indices env ``env`` runs, in order (all of them, recorded or not)."""
    q = self.quota
    return [j for j in range(env * q, (env + 1) * q) if j < self.num_episodes]

  @property
  def pending(self) -> list[int]:
    """Episode indices still to run, sorted."""
    return sorted(j for queue in self._queues for j in queue)

  def tile(self, episode: int) -> int:
    """Flat terrain tile index (row * cols + col) of episode ``episode``: the seed's
    permutation of the tiles, repeated, so the tiles are covered evenly."""
    return int(self._tiles[episode % self.num_tiles])

  def episode_seed(self, episode: int) -> int:
    """Seed of the random draws at the reset that starts episode ``episode``."""
    return self.seed * SEED_STRIDE + episode

  def next_episode(self, env: int) -> tuple[int | None, int, int]:
    """What env ``env`` runs next: ``(episode index or None for a spare, tile, seed)``.

    Each call consumes one entry of the env's queue."""
    if self._queues[env]:
      j = self._queues[env].pop(0)
      return j, self.tile(j), self.episode_seed(j)
    k = self._spares[env]
    self._spares[env] += 1
    spare = self.seed * SEED_STRIDE + SPARE_OFFSET + env * 10_000 + k
    return None, (env + k) % self.num_tiles, spare
