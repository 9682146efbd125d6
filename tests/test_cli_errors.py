"""The command line: bad options end in a message naming the option and exit code 2, never a
traceback; global options are accepted after the command too. All run in-process through
``stealth_onboard.cli.main``."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest

from stealth_onboard import cli
from stealth_onboard.cli import main

MISSIONS = Path(__file__).resolve().parent.parent / "missions"
SCEN = str(MISSIONS / "scenario1.yaml")


@pytest.mark.parametrize("url", [
    "foo:bar",  # no scheme we know
    "udpin:127.0.0.1:99999",  # port out of range (pymavlink: OverflowError from bind)
    "udpin:127.0.0.1:0",
    "tcp:host:notaport",  # pymavlink: ValueError from int()
    "udpout:127.0.0.1:",
    "udpin::14550",
    "udpin:127.0.0.1:5000:6000",  # pymavlink: "UDP ports must be specified as host:port"
    "tcp:127.0.0.1: 5760",
    "",
    "COM",
])
def test_run_connect_is_checked_like_link_url(url, capsys, tmp_path):
    rc = main(["run", "--connect", url])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert "--connect" in err and repr(url) in err, err
    assert "Traceback" not in err
    # the same URL in a configuration file is refused with the same words, naming link.url
    from stealth_onboard.daemon.config import check_url
    from stealth_onboard.validation import FieldError

    with pytest.raises(FieldError) as in_file:
        check_url(url, "daemon.yaml", "link.url")
    assert str(in_file.value).split("link.url: ", 1)[1] == err.split("--connect: ", 1)[1].strip()


def test_run_connect_with_a_config_file_is_checked_too(tmp_path, capsys):
    example = MISSIONS / "daemon.example.yaml"
    rc = main(["run", "--config", str(example), "--connect", "udpin:127.0.0.1:99999"])
    assert rc == 2 and "--connect" in capsys.readouterr().err


@pytest.mark.parametrize(("argv", "names"), [
    (["run", "--connect", "udpin:127.0.0.1:14550", "--goal", "1,2"], "--goal"),
    (["run", "--connect", "udpin:127.0.0.1:14550", "--goal", "nan,1,2"], "--goal"),
    (["run", "--connect", "udpin:127.0.0.1:14550", "--summary", "/no/such/dir/s.json"],
     "--summary"),
    (["run", "--connect", "udpin:127.0.0.1:14550", "--tlog", "/no/such/dir/x.tlog"], "--tlog"),
    (["plan", SCEN, "--out", "/no/such/dir/r.csv"], "--out"),
    (["plan", SCEN, "--export", "/no/such/dir/r.plan"], "--export"),
    (["plan", SCEN, "--budget-ms", "-5"], "--budget-ms"),
    (["replay", SCEN, "--speedup", "-1"], "--speedup"),
    (["replay", SCEN, "--speedup", "0"], "--speedup"),
    (["replay", SCEN, "--speedup", "inf"], "--speedup"),
    (["replay", SCEN, "--loss", "1.5"], "--loss"),
    (["replay", SCEN, "--signing-key", "/no/such/key"], "--signing-key"),
    (["replay", SCEN, "--tlog", "/no/such/dir/x.tlog"], "--tlog"),
    (["replay", SCEN, "--plots", "/dev/null/figures"], "--plots"),
    (["compare", SCEN, "--plots", "/dev/null/figures"], "--plots"),
    (["plan", SCEN, "--out", str(MISSIONS)], "--out"),  # a folder
])
def test_bad_options_are_errors_naming_them(argv, names, capsys):
    """Each is refused before anything runs (a replay would start processes)."""
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse's own errors: usage, message, exit 2
        rc = exc.code
    err = capsys.readouterr().err
    assert rc == 2, err
    assert names in err and "Traceback" not in err, err


@pytest.fixture
def log_level(monkeypatch):
    """The level main() configures logging with."""
    seen = []
    monkeypatch.setattr(cli.logging, "basicConfig", lambda **kw: seen.append(kw["level"]))
    return seen


@pytest.mark.parametrize(("argv", "level"), [
    (["plan", SCEN, "--no-refine"], logging.WARNING),
    (["-v", "plan", SCEN, "--no-refine"], logging.INFO),
    (["plan", SCEN, "--no-refine", "-v"], logging.INFO),
    (["plan", "-v", SCEN, "--no-refine"], logging.INFO),
    (["-v", "plan", SCEN, "--no-refine", "--verbose"], logging.DEBUG),
])
def test_verbose_before_or_after_the_command(argv, level, log_level, capsys):
    assert main(argv) == 0
    assert log_level == [level]


def test_every_command_takes_verbose_after_it(capsys):
    commands = cli.build_parser()._subparsers._group_actions[0].choices
    assert {"evaluate", "plan", "compare", "run", "replay"} <= set(commands)
    for name in commands:
        with pytest.raises(SystemExit) as done:
            main([name, "-v", "--help"])
        assert done.value.code == 0, name
        assert "-v, --verbose" in capsys.readouterr().out, name


def test_a_file_that_cannot_be_written_is_an_error_not_a_traceback(monkeypatch, capsys):
    """What no option check can foresee (a full disk): a message naming the file, exit 1."""
    import stealth_onboard.analysis.evaluate as evaluate

    def full_disk(path, *args, **kw):
        raise OSError(28, "No space left on device", str(path))

    monkeypatch.setattr(evaluate, "write_route_csv", full_disk)
    assert main(["plan", SCEN, "--no-refine", "--out", "route.csv"]) == 1
    err = capsys.readouterr().err
    assert "route.csv: No space left on device" in err and "Traceback" not in err, err
