"""Long commands report progress like the rest (twinrig.report.Progress): ``twinrig sim
--video`` while it renders, ``twinrig report`` while it draws; and the fractions behind the
bars are the work's own (the replay's control steps, the figures saved), rising to 1.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from planners.belt import BeltMoveSpec, plan_belt
from twinrig.cli import main as twinrig


def _need_renderer() -> None:
    from sim.video import renderer_status

    why = renderer_status()
    if why is not None:
        pytest.skip(f"no offscreen renderer here: {why}")


@pytest.fixture(scope="module")
def plan_dir(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("plan") / "belt"
    plan_belt(BeltMoveSpec(q_to=0.05)).save(d)
    return d


def _progress_lines(err: str, label: str) -> list[int]:
    """The percentages of the plain progress lines ``  <label>  NN %``."""
    out = []
    for line in err.splitlines():
        if line.startswith(f"  {label}") and line.endswith("%"):
            out.append(int(line[len(label) + 2:].split()[0]))
    return out


def test_render_frames_reports_the_replay_it_has_done(plan_dir):
    _need_renderer()
    from planners.plan import Plan
    from sim.video import render_frames

    plan = Plan.load(plan_dir)
    seen: list[float] = []
    t, frames = render_frames(plan, "belt_drive", settle=0.01, progress=seen.append)
    f = np.array(seen)
    assert f[0] == 0.0 and f[-1] == 1.0 and np.all(np.diff(f) > 0), "rising from 0 to 1"
    assert 50 <= f.size <= 202, "about a hundred reports, whatever the run's length"
    assert frames.shape[0] == t.size >= 2


def test_sim_video_shows_its_progress(plan_dir, tmp_path, capsys):
    _need_renderer()
    rc = twinrig(["sim", "belt", "--plan", str(plan_dir), "--out", str(tmp_path / "run"),
                  "--settle", "0.01", "--video"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    pct = _progress_lines(err, "rendering camera frames offscreen")
    assert pct and pct[0] == 0 and pct[-1] == 100 and pct == sorted(pct), err
    assert "\r" not in err, "plain lines off a terminal"
    assert "camera frames added" in out


def test_report_shows_its_progress(plan_dir, tmp_path, capsys):
    run = tmp_path / "run"
    assert twinrig(["sim", "belt", "--plan", str(plan_dir), "--out", str(run), "--settle",
                    "0.01", "--no-rerun"]) == 0
    capsys.readouterr()
    assert twinrig(["report", str(run)]) == 0
    out, err = capsys.readouterr()
    pct = _progress_lines(err, f"drawing the figures of {run}")
    assert pct and pct[0] == 0 and pct[-1] == 100, err
    n = len(list((run / "report").glob("*.png")))
    assert n >= 1 and f"{n} figures" in out


def test_write_report_counts_the_figures_it_saved(plan_dir, tmp_path):
    from twinrig.figures.build import write_report
    from twinrig.figures.source import open_source

    seen: list[float] = []
    rep = write_report(open_source(plan_dir, None), tmp_path / "rep", progress=seen.append)
    n = len(rep.pngs)
    assert seen == [0.0] + [(i + 1) / n for i in range(n)]
