"""``stealth-onboard campaign``: bad requests are messages (exit 2) before any work; a small
local run prints its summary (--json), the reference comparison and writes the report."""

import json

import pytest

from stealth_onboard.cli import main
from stealth_onboard.layouts import generate, write_layouts


@pytest.fixture(scope="module")
def layouts(tmp_path_factory):
    d = tmp_path_factory.mktemp("layouts")
    write_layouts(d, generate("paper", 2, seed=4))
    return d


def _err(capsys, argv) -> str:
    assert main(argv) == 2
    return capsys.readouterr().err


def test_bad_requests_are_messages(layouts, tmp_path, capsys):
    out = str(tmp_path / "r.parquet")
    assert "--reference apply to compare's flights only" in _err(
        capsys, ["campaign", str(layouts), "--replay", "--reference", "--out", out])
    assert "no such file or folder" in _err(capsys, ["campaign", str(tmp_path / "nope"),
                                                     "--out", out])
    f = tmp_path / "f.parquet"
    f.write_text("x")
    assert "not a campaign results folder" in _err(capsys, ["campaign", str(layouts),
                                                            "--out", str(f)])
    bad = tmp_path / "bad.yaml"
    bad.write_text((layouts / "paper-s4-k000.yaml").read_text().replace(
        "max_roll_deg: 45.0", "max_roll_deg: -3"))
    msg = _err(capsys, ["campaign", str(bad), "--out", out])
    assert "bad.yaml" in msg and "max_roll_deg" in msg
    assert not (tmp_path / "r.parquet").exists()  # nothing was started or written
    for argv, text in ((["--algorithms", "astar"], "unknown algorithm 'astar'"),
                       (["--situations", "static"], "unknown situation 'static'"),
                       (["--budget", "sas=0"], "expected a positive integer"),
                       (["--budget", "dijkstra=5"], "unknown algorithm 'dijkstra'"),
                       (["--workers", "2", "--address", "127.0.0.1:6379"], "not allowed with"),
                       (["--address", "nohost"], "expected HOST:PORT")):
        with pytest.raises(SystemExit) as e:
            main(["campaign", str(layouts), "--out", out, *argv])
        assert e.value.code == 2
        assert text in capsys.readouterr().err, argv


def test_a_locked_results_folder_is_refused(layouts, tmp_path, capsys):
    from stealth_onboard.campaign.store import ResultStore

    st = ResultStore(tmp_path / "r.parquet")
    st.lock()
    try:
        assert "in use by another campaign" in _err(
            capsys, ["campaign", str(layouts), "--out", str(st.path)])
    finally:
        st.unlock()


@pytest.mark.sil
def test_local_run_summary_reference_and_report(layouts, tmp_path, capsys):
    out, rep = tmp_path / "r.parquet", tmp_path / "rep"
    argv = ["campaign", str(layouts), "--algorithms", "improved-astar,sas", "--situations",
            "original", "--budget", "improved-astar=30,sas=3000,reference=20000",
            "--reference", "--workers", "2", "--out", str(out), "--report", str(rep),
            "--json"]
    assert main(argv) == 0
    cap = capsys.readouterr()
    s = json.loads(cap.out)
    assert (s["tasks"], s["rows"]) == (6, 6)
    assert {(g["algorithm"], g["family"], g["n"]) for g in s["groups"]} == {
        ("improved-astar", "paper", 2), ("sas", "paper", 2), ("reference", "paper", 2)}
    gaps = {g["algorithm"]: g for g in s["reference"]["gaps"]}
    assert set(gaps) == {"improved-astar", "sas"}
    ref_ok = s["groups"][[g["algorithm"] for g in s["groups"]].index("reference")]["success"]
    for g in gaps.values():  # a pair per layout where the reference flew a successful route
        assert g["pairs"] == round(2 * ref_ok)
        assert g["matched"] + g["longer"] + g["behind"] + g["failed"] == g["pairs"]
    assert "6/6 done" in cap.err and "tasks/min" in cap.err
    assert sorted(p.name for p in rep.iterdir()) == [
        "p_h_ecdf.png", "plan_time_vs_radars.png", "success_vs_radars.png"]
    # the text summary of the stored rows, without running anything
    assert main(argv[:-1]) == 0
    cap = capsys.readouterr()
    assert "(6 from before)" in cap.err and "gap to the reference" in cap.out
