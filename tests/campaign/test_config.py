"""The campaign file: checked whole before anything runs; identities are hashes."""

from __future__ import annotations

from pathlib import Path

import pytest

from campaign.config import CampaignError, load_campaign
from tests.campaign.conftest import campaign_file, hop, run_mintraj

pytestmark = pytest.mark.offline


def test_grid_times_flights_gives_every_run_once_with_stable_ids(tmp_path: Path) -> None:
    path = campaign_file(tmp_path, plans=hop("g", "[[10.0, 0.0, 0.0], [0.0, 10.0, 0.0]]"),
                         seeds=3, gusts="[0.0, 2.0]")
    c = load_campaign(path)
    assert len(c.plans) == 2 and len(c.runs) == 2 * 3 * 2
    assert len({r.run_id for r in c.runs}) == len(c.runs)
    again = load_campaign(path)
    assert [r.run_id for r in again.runs] == [r.run_id for r in c.runs]
    # A change in what defines a flight or a plan is a new identity; a comment is not.
    path.write_text(path.read_text() + "\n# a comment\n")
    assert [r.run_id for r in load_campaign(path).runs] == [r.run_id for r in c.runs]
    path.write_text(path.read_text().replace("jerk_max_m_s3 = 0.85", "jerk_max_m_s3 = 0.8"))
    changed = load_campaign(path)
    assert not {r.run_id for r in changed.runs} & {r.run_id for r in c.runs}


@pytest.mark.parametrize(("edit", "message"), [
    (("seeds = 2", "seeds = -1"), "flights.seeds"),
    (("gust_m_s = [2.0]", "gust_m_s = [\"strong\"]"), "flights.gust_m_s"),
    (("vehicles = [\"quadrotor\"]", "vehicles = [\"quadcopter\"]"), "unknown 'quadcopter'"),
    (("limits = [\"brisk\"]", "limits = [\"brsk\"]"), "unknown 'brsk'"),
    (("[flights]", "[flights]\nspeed = 3"), "unknown key 'speed'"),
    (("segments = 6", "segmnts = 6"), "unknown method key"),
    (("model = \"point-mass\"", "model = \"blimp\""), "model"),
    (("[flights]", "[flights]\nbackends = [\"mavsdk\"]"), "mavsdk paces"),
    (("[flights]", "[link_faults.late]\ndelay_s = 0.1\n[flights]\nlink_faults = [\"late\"]"),
     "wall-clock faults"),
])
def test_a_bad_campaign_file_is_one_line_and_exit_2_before_anything_runs(
        tmp_path: Path, edit: tuple[str, str], message: str) -> None:
    path = campaign_file(tmp_path, plans=hop("g"))
    text = path.read_text()
    assert edit[0] in text
    path.write_text(text.replace(edit[0], edit[1], 1))
    with pytest.raises(CampaignError, match=message.replace("[", r"\[")):
        load_campaign(path)
    done = run_mintraj("campaign", str(path), "--out", str(tmp_path / "out"), timeout_s=120)
    assert done.returncode == 2, done.stderr
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and message.split("'")[0] in lines[0], done.stderr
    assert not (tmp_path / "out" / "results.parquet").exists()
