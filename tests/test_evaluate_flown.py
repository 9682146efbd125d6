"""`stealth-onboard evaluate` on a replay's flown track (sim/replay.py's flown-track.csv).

The fixture is every 4th row of the flown-track.csv of a lock-step replay of scenario 1
(seed 0): it passes the pop-up T4's trigger at 50 s and, in the climb, 23 points a few cm
above the 3 km ceiling.
"""

import csv
import json
from pathlib import Path

import numpy as np

from stealth_onboard.cli import main

HERE = Path(__file__).resolve().parent
FLOWN = HERE / "flown_track_scenario1.csv"
SCEN1 = str(HERE.parent / "missions" / "scenario1.yaml")


def _columns(path=FLOWN):
    with path.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def test_evaluate_reads_the_flown_track_and_agrees_with_the_replay(capsys):
    """Its own times, heading and roll are used: P_Net and the active radars per point are the
    replay's (which evaluated the same track); breaches of the region are violations."""
    assert main(["evaluate", SCEN1, str(FLOWN), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    col = _columns()
    pts = d["points"]
    assert len(pts) == len(col["t_s"])
    np.testing.assert_allclose([p["t_s"] for p in pts], col["t_s"])
    np.testing.assert_allclose([p["p_net"] for p in pts], col["p_net"], atol=1e-5)
    active = [sum(r["active"] for r in p["radars"]) for p in pts]
    np.testing.assert_array_equal(active, col["active_radars"])
    assert max(col["p_net"]) > 0.25  # the comparison covers a track with detection on it
    above = np.flatnonzero(col["z_km"] > 3.0 + 1e-6)
    assert len(above) > 0
    region = [v for v in d["summary"]["violations"] if v["kind"] == "region"]
    assert [v["index"] for v in region] == above.tolist()
    assert all(v["excess"] < 0.001 for v in region)  # cm, not km: a finding, not a refusal


def test_flown_track_table_says_how_far_outside(capsys):
    assert main(["evaluate", SCEN1, str(FLOWN)]) == 0
    out = capsys.readouterr().out
    assert " m outside the region" in out and "0.000 km outside" not in out


def test_an_unknown_column_is_an_error_naming_file_and_column(tmp_path, capsys):
    bad = tmp_path / "flown.csv"
    text = FLOWN.read_text().splitlines()
    bad.write_text("\n".join([text[0].replace("p_net", "pnet"), *text[1:5]]) + "\n")
    assert main(["evaluate", SCEN1, str(bad)]) == 2
    err = capsys.readouterr().err
    assert "flown.csv: header" in err and "'pnet'" in err and "Traceback" not in err


def test_time_going_back_is_an_error_naming_line_and_column(tmp_path, capsys):
    bad = tmp_path / "flown.csv"
    text = FLOWN.read_text().splitlines()
    row = text[3].split(",")
    row[0] = "0.0"
    bad.write_text("\n".join([*text[:3], ",".join(row), *text[4:6]]) + "\n")
    assert main(["evaluate", SCEN1, str(bad)]) == 2
    err = capsys.readouterr().err
    assert "flown.csv: line 4, column t_s" in err and "Traceback" not in err
