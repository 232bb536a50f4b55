"""What a wait shows (`client._progress`): a bar on a terminal, lines elsewhere, and no rate
before there is one to tell."""

from __future__ import annotations

import io
import re

from client import _models as m
from client._progress import LINE_SECONDS, Progress

RATE = re.compile(r"(\d+\.?\d*)ep/s")


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def _job(episode: int, status: str = "running", total: int = 10_000) -> m.Job:
    moment = "2026-01-01T00:00:00Z"
    return m.Job.model_validate(
        {
            "id": "job_x",
            "name": "long",
            "status": status,
            "config": {},
            "progress": {"episode": episode, "total": total, "global_hypervolume": 2.5},
            "steps": 0,
            "wall_time": 0.0,
            "attempts": 1,
            "cancel_requested": False,
            "error": None,
            "sweep_id": None,
            "quality": None,
            "created_at": moment,
            "started_at": moment,
            "finished_at": None,
            "updated_at": moment,
        }
    )


def test_a_wait_joining_a_running_job_shows_no_rate_before_a_second_answer():
    terminal = _Terminal()
    progress = Progress(True, terminal)
    progress.job(_job(5961))  # the episodes done before the wait began are not its own
    shown = terminal.getvalue()
    assert "5961/10000" in shown and "?ep/s" in shown and "<?" in shown
    assert not RATE.search(shown), shown
    progress.close()


def test_off_a_terminal_a_wait_prints_a_line_now_and_then_and_at_the_end():
    now = [0.0]
    log = io.StringIO()
    progress = Progress(True, log, clock=lambda: now[0])
    for moment, episode in [(0, 100), (5, 150), (16, 260), (20, 300), (31, 410)]:
        now[0] = float(moment)
        progress.job(_job(episode))
    now[0] = 33.0
    progress.job(_job(10_000, "succeeded"))
    progress.close()
    lines = log.getvalue().splitlines()
    assert "\r" not in log.getvalue()
    assert len(lines) == 4  # at 0, 16 and 31 s (at least LINE_SECONDS apart), and the end
    assert LINE_SECONDS == 15.0
    assert lines[0].startswith("long: 100/10000 ep [00:00 elapsed, ? left, ?ep/s, running")
    # the rate from the first answer: 160 episodes in 16 s
    assert lines[1].startswith("long: 260/10000 ep [00:16 elapsed, 16:14 left, 10.00ep/s")
    assert lines[3].startswith("long: 10000/10000 ep [00:33 elapsed") and "succeeded" in lines[3]


def test_no_progress_is_shown_when_it_is_off():
    for out in (_Terminal(), io.StringIO()):
        progress = Progress(False, out)
        progress.job(_job(10, "succeeded"))
        progress.close()
        assert out.getvalue() == ""
