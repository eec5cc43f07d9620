"""Student networks of FocusNav (paper §IV) and the baselines; pure torch."""

from focusnav.grid import BevGridCfg
from focusnav.models.attention import (
  MetricPositionEmbedding,
  ProprioceptionGuidedCrossAttention,
  WaypointGuidedCrossAttention,
)
from focusnav.models.bev_encoder import (
  BEVEncoder,
  TraversabilityDecoder,
  VoxelFeatureEncoding,
  traversability_loss,
  voxel_indices,
)
from focusnav.models.config import METHODS, StudentModelCfg
from focusnav.models.gating import (
  StabilityAwareGate,
  gate_loss,
  gumbel_hard_gate,
  hybrid_map_embedding,
)
from focusnav.models.policy import (
  AuxiliaryLosses,
  GruPolicy,
  StudentInput,
  StudentOutput,
  StudentPolicy,
)
from focusnav.models.waypoint_predictor import (
  WaypointPrediction,
  WaypointPredictor,
  waypoint_loss,
)

__all__ = [
  "METHODS",
  "AuxiliaryLosses",
  "BEVEncoder",
  "BevGridCfg",
  "GruPolicy",
  "MetricPositionEmbedding",
  "ProprioceptionGuidedCrossAttention",
  "StabilityAwareGate",
  "StudentInput",
  "StudentModelCfg",
  "StudentOutput",
  "StudentPolicy",
  "TraversabilityDecoder",
  "VoxelFeatureEncoding",
  "WaypointGuidedCrossAttention",
  "WaypointPrediction",
  "WaypointPredictor",
  "gate_loss",
  "gumbel_hard_gate",
  "hybrid_map_embedding",
  "traversability_loss",
  "voxel_indices",
  "waypoint_loss",
]
