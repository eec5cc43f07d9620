"""A FocusNav student that is the blind gait alone: the committed perception, the GRU
and head of a gait checkpoint with the m_h weights at zero (what `distill --init-gait`
starts from, before any update). Usage: python blind_student.py GAIT_CKPT OUT.pt"""
import sys

from focusnav.learning.gait import hand_over
from focusnav.models.checkpoint import save_student
from focusnav.models.config import StudentModelCfg
from focusnav.models.policy import StudentPolicy
from focusnav.perception.pretrain import load_perception, load_pretrained, perception_state
from focusnav.workflows.gait import load_gait

INIT = "results/pretrain/walk/both_skip/checkpoint.pt"
pretrained, _ = load_pretrained(INIT)
student = StudentPolicy(StudentModelCfg(traversability_skip=pretrained.cfg.traversability_skip))
load_perception(student, perception_state(pretrained))
hand_over(student, load_gait(sys.argv[1])[0], student.cfg.d_model)
save_student(student, sys.argv[2])
print("wrote", sys.argv[2])
