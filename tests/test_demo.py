"""``make demo``'s student stage: the committed FocusNav student on one episode, with
its report (top-down track) and an MP4, and nothing when no student is committed."""

import json

import pytest

from focusnav.models.checkpoint import save_student
from focusnav.models.config import StudentModelCfg
from focusnav.models.policy import StudentPolicy
from focusnav.workflows.demo import DemoConfig, _student_stage, policy_video


def test_no_committed_student_skips_its_episode(tmp_path):
  cfg = DemoConfig(student_dir=str(tmp_path / "none"))
  assert _student_stage(cfg, tmp_path, "mujoco-c", "cpu") is None
  (tmp_path / "empty").mkdir()
  cfg = DemoConfig(student_dir=str(tmp_path / "empty"))
  assert _student_stage(cfg, tmp_path, "mujoco-c", "cpu") is None


@pytest.mark.slow
def test_the_newest_student_plays_one_episode_with_its_track_and_video(tmp_path):
  """A student (random, made to fall) saved as a distillation's checkpoints: the
  newest is played;
  the note says which teacher it learned from; the track and the MP4 are written."""
  import torch

  torch.manual_seed(0)
  folder = tmp_path / "seed0"
  folder.mkdir()
  policy = StudentPolicy(StudentModelCfg(traversability_skip=True))
  with torch.no_grad():  # joint targets far off: it falls at once, the episode is short
    policy.policy.head[-1].bias.fill_(4.0)
  for it in (5, 40):
    save_student(policy, folder / f"model_{it}.pt", teacher_kind="pilot")
  cfg = DemoConfig(
    student_dir=str(folder), student_scenario="flat-static", video_size=(120, 160)
  )
  out = _student_stage(cfg, tmp_path / "run", "mujoco-c", "cpu")
  assert out["checkpoint"].endswith("model_40.pt") and out["teacher"] == "pilot"
  assert "from the pilot" in out["note"] and "flat-static" in out["note"]
  assert (tmp_path / "run" / "student" / "report.html").is_file()
  assert list((tmp_path / "run" / "student").rglob("*.png"))  # the top-down track
  video = tmp_path / "run" / "student" / "student.mp4"
  assert out["video"] == str(video) and video.stat().st_size > 1000
  # The MP4 is of the episode the report counts: the same seeded episode, the same
  # start, goal and outcome.
  (counted,) = [
    json.loads(x) for x in (tmp_path / "run" / "student" / "episodes.jsonl").open()
  ]
  shown = out["video_record"]
  assert shown["episode"] == counted["episode"] == 0
  for key in ("start_xy", "goal_xy", "episode_seed", "success", "failed"):
    assert shown[key] == counted[key], key
  assert shown["duration_s"] == pytest.approx(counted["duration_s"])
  assert "student.mp4 shows this episode" in out["note"]


@pytest.mark.slow
def test_a_video_that_needs_a_success_waits_for_one(tmp_path):
  """``scripted:fall@3`` never succeeds: after its tries, no video (the student test
  above writes one that does not need a success)."""
  path = tmp_path / "a.mp4"
  assert (
    policy_video(
      "scripted:fall@3", "flat-static", path, 2, "mujoco-c", "cpu", size=(120, 160)
    )
    is None
  )
  assert not path.exists()


def test_the_index_leads_with_the_pilot_and_links_every_report(tmp_path):
  """index.html: the pilot's section (video, report) before the student's before
  the oracle's smoke check, with paths relative to the run folder; a missing
  student says so."""
  from focusnav.workflows.demo import write_index

  pilot = {
    "note": "the pilot <walks>",
    "report": str(tmp_path / "pilot" / "report.html"),
    "video": str(tmp_path / "pilot" / "pilot_success.mp4"),
  }
  page = write_index(tmp_path, pilot, None, str(tmp_path / "evaluate" / "report.html"))
  text = page.read_text()
  assert page == tmp_path / "index.html"
  i_pilot, i_student, i_oracle = (
    text.index("1. The pilot"),
    text.index("2. The student"),
    text.index("3. The oracle"),
  )
  assert i_pilot < i_student < i_oracle
  assert '<video src="pilot/pilot_success.mp4"' in text
  assert 'href="pilot/report.html"' in text and 'href="evaluate/report.html"' in text
  assert "the pilot &lt;walks&gt;" in text and "No committed student" in text
