"""Daemon configuration: the example loads, defaults, every bad value names its field."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest
import yaml

from stealth_onboard.daemon.config import (
    ConfigError,
    DaemonConfig,
    build_planner,
    load_config,
    load_threats_file,
)
from stealth_onboard.link.messages import MavComponent
from stealth_onboard.physics.detection import HIGH_DETECTION
from stealth_onboard.physics.rcs import EllipsoidRcs
from stealth_onboard.planning.dstar import DStarOptions
from stealth_onboard.planning.improved_astar import IMPROVED, PAPER, ImprovedAStarOptions
from stealth_onboard.planning.steps import StepRule

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "missions" / "daemon.example.yaml"

MINIMAL = {
    "link": {"url": "udpin:127.0.0.1:14551"},
    "vehicle": {"speed_km_h": 500},
    "region": {"x_km": [0, 25], "y_km": [0, 25], "z_km": [0, 3]},
    "rcs": {"model": "constant", "sigma_m2": 0.1},
}


def write(tmp_path: Path, data: dict, name: str = "daemon.yaml") -> Path:
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data))
    return p


def with_(base: dict, dotted: str, value) -> dict:
    """A deep copy of ``base`` with ``dotted`` (a.b.c) set to ``value``."""
    import copy

    out = copy.deepcopy(base)
    node = out
    *parents, last = dotted.split(".")
    for k in parents:
        node = node.setdefault(k, {})
    node[last] = value
    return out


def test_example_loads_and_is_complete():
    cfg = load_config(EXAMPLE)
    assert isinstance(cfg, DaemonConfig)
    assert cfg.link.compid == MavComponent.PATHPLANNER == 195
    assert cfg.origin is not None and cfg.goal is not None
    assert isinstance(cfg.detection.rcs, EllipsoidRcs)
    assert cfg.reports.c2_per_m2 == (1e-26, 1e-9)
    assert cfg.link.signing is None


def test_example_documents_every_field():
    """Every key of the example appears in docs/configuration.md."""
    doc = (ROOT / "docs" / "configuration.md").read_text()

    def keys(d, prefix=""):
        for k, v in d.items():
            name = f"{prefix}{k}"
            yield name
            if isinstance(v, dict) and k not in ("rcs", "options"):
                yield from keys(v, name + ".")

    data = yaml.safe_load(EXAMPLE.read_text())
    missing = [k for k in keys(data) if f"`{k}`" not in doc]
    assert not missing, f"undocumented in docs/configuration.md: {missing}"
    for k in ("link.signing.key_file", "link.signing.link_id", "threats_file", "link.baud"):
        assert f"`{k}`" in doc


def test_defaults(tmp_path):
    cfg = load_config(write(tmp_path, MINIMAL))
    assert (cfg.link.sysid, cfg.link.compid) == (1, 195)
    assert (cfg.link.vehicle_sysid, cfg.link.vehicle_compid) == (1, 1)
    assert cfg.cycle.rate_hz == 1.0 and cfg.cycle.budget_ms == 200.0
    assert cfg.cycle.budget_s == pytest.approx(0.2) and cfg.cycle.period_s == 1.0
    assert cfg.planner.name == "improved-astar" and cfg.planner.options == IMPROVED
    assert cfg.planner.isolation == "process"  # the planner in its own process
    assert (cfg.planner.process_timeout_s, cfg.planner.start_timeout_s) == (5.0, 120.0)
    assert cfg.origin is None and cfg.goal is None and cfg.known_threats == ()
    assert cfg.limits.max_roll_deg == 45.0
    assert cfg.limits.speed_m_s == pytest.approx(500 / 3.6)
    assert cfg.bank_limit.policy == "report"
    assert cfg.speed_tolerance_pct == 10.0
    assert cfg.logs.tlog is None and cfg.logs.missions_dir is None
    assert cfg.reports.seq_scope == "threat"
    assert cfg.detection.scans == 3 and cfg.detection.fusion.k0 is None


def test_frozen(tmp_path):
    cfg = load_config(write(tmp_path, with_(MINIMAL, "planner.options", {"climbs_km": [0, 1]})))
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.cycle = None  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.link.url = "x"  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.planner.options.climbs_km = (0.0,)  # type: ignore[misc]
    assert cfg.planner.options.climbs_km == (0.0, 1.0)  # a list read as a tuple of floats


BAD = [
    ("link.url", "http://x", "link.url"),
    ("link.url", "udpin:127.0.0.1:99999", "link.url"),
    ("link.url", "udpin:14550", "link.url"),
    ("link.sysid", 0, "link.sysid"),
    ("link.sysid", 256, "link.sysid"),
    ("link.compid", 1.5, "link.compid"),
    ("link.compid", "195", "link.compid"),
    ("link.vehicle_compid", True, "link.vehicle_compid"),
    ("link.bogus", 1, "link.bogus"),
    ("cycle.rate_hz", 0, "cycle.rate_hz"),
    ("cycle.rate_hz", ".nan", "cycle.rate_hz"),
    ("cycle.budget_ms", 1000, "cycle.budget_ms"),
    ("cycle.budget_ms", -5, "cycle.budget_ms"),
    ("cycle", {"budget_work": 0, "work_units_per_ms": 1000}, "cycle.budget_work"),
    ("cycle", {"budget_work": "1e5", "work_units_per_ms": 1000}, "cycle.budget_work"),
    ("cycle", {"budget_work": 100000}, "cycle.work_units_per_ms"),
    ("cycle", {"budget_work": 100000, "work_units_per_ms": -1}, "cycle.work_units_per_ms"),
    ("cycle", {"budget_work": 2e6, "work_units_per_ms": 1000}, "cycle.budget_work"),
    ("cycle", {"budget_work": 1e5, "work_units_per_ms": 1e3, "budget_ms": 100},
     "cycle.budget_work"),
    ("cycle", {"work_units_per_ms": 1000}, "cycle.work_units_per_ms"),
    ("planner.name", "bfs", "planner.name"),
    ("planner.options", [1], "planner.options"),
    ("planner.options", {"not an id": 1}, "planner.options.not an id"),
    ("planner.options.warp", 9, "planner.options.warp"),
    ("planner.options.peak_rate", -1, "planner.options.peak_rate"),
    ("planner.options.horizon", 2.5, "planner.options.horizon"),
    ("planner.options.turns_deg", [0, "x"], "planner.options.turns_deg"),
    ("planner.options.climbs_km", [0.5], "planner.options.climbs_km"),
    ("planner.options.initial_h", "exact", "planner.options.initial_h"),
    ("planner.options.step_rule", {"min_km": -1}, "planner.options.step_rule.min_km"),
    ("planner.options.step_rule", {"min_km": 3, "max_km": 2}, "planner.options.step_rule.max_km"),
    ("planner", {"name": "sas", "options": {"rho_deg": 200}}, "planner.options.rho_deg"),
    ("planner", {"name": "sas", "options": {"horizon": 3}}, "planner.options.horizon"),
    ("planner", {"name": "dstar", "options": {"horizontal": 12}}, "planner.options.horizontal"),
    ("planner.weights.p_limit", 0, "planner.weights.p_limit"),
    ("planner.weights.peak_rate", -1, "planner.weights.peak_rate"),
    ("planner.weights.popup_margin", 1.5, "planner.weights.popup_margin"),
    ("planner.weights.popup_margin", -0.1, "planner.weights.popup_margin"),
    ("planner.refine.peak_weight", 20, "planner.refine.peak_weight"),  # planner.weights.peak_rate
    ("planner.refine.enabled", "yes", "planner.refine.enabled"),
    ("planner.refine.plan_share", 0, "planner.refine.plan_share"),
    ("planner.refine.plan_share", 1.5, "planner.refine.plan_share"),
    ("planner.refine", {"step_km": 0.2, "min_step_km": 0.3}, "planner.refine.min_step_km"),
    ("planner.refine.climb_fraction", 2, "planner.refine.climb_fraction"),
    ("planner.refine.max_sweeps", 2.5, "planner.refine.max_sweeps"),
    ("planner.refine.bogus", 1, "planner.refine.bogus"),
    ("planner.isolation", "fork", "planner.isolation"),
    ("planner.isolation", "", "planner.isolation"),
    ("planner.process_timeout_s", 0, "planner.process_timeout_s"),
    ("planner.process_timeout_s", "5", "planner.process_timeout_s"),
    ("planner.start_timeout_s", -1, "planner.start_timeout_s"),
    ("vehicle.speed_km_h", -1, "vehicle.speed_km_h"),
    ("vehicle.max_roll_deg", 90, "vehicle.max_roll_deg"),
    ("vehicle.max_pitch_deg", "60", "vehicle.max_pitch_deg"),
    ("region.x_km", [5, 1], "region.x_km"),
    ("region.y_km", [0], "region.y_km"),
    ("origin", {"lat_deg": 91, "lon_deg": 0}, "origin.lat_deg"),
    ("origin", {"lat_deg": 1}, "origin.lon_deg"),
    ("goal", {"x_km": 30, "y_km": 1, "z_km": 1}, "goal"),
    ("goal", {"x_km": 3, "y_km": 1, "z_km": 1, "radius_km": 0}, "goal.radius_km"),
    ("rcs", {"model": "sphere"}, "rcs.model"),
    ("detection.scans", 0, "detection.scans"),
    ("detection.fusion.k0", 0, "detection.fusion.k0"),
    ("reports.max_distance_km", 0, "reports.max_distance_km"),
    ("reports.c1", [0, 2], "reports.c1"),
    ("reports.c2_per_m2", ["1e-26", "1e-9"], "reports.c2_per_m2"),  # YAML text, not numbers
    ("reports.alt_m", [100, 0], "reports.alt_m"),
    ("reports.seq_scope", "global", "reports.seq_scope"),
    ("reports.max_threats", 0, "reports.max_threats"),
    ("bank_limit.policy", "ignore", "bank_limit.policy"),
    ("bank_limit.param", "RLL", "bank_limit.param"),
    ("decision.unsafe_p_net", 1.5, "decision.unsafe_p_net"),
    ("decision.min_improvement", -0.1, "decision.min_improvement"),
    ("decision.peak_weight", 20, "decision.peak_weight"),  # moved: planner.weights.peak_rate
    ("decision.bogus", 1, "decision.bogus"),
    ("decision.settle_s", -1, "decision.settle_s"),
    ("decision.unsafe_min_gain", 1.5, "decision.unsafe_min_gain"),
    ("decision.answer_new_threats", "sometimes", "decision.answer_new_threats"),
    ("decision.wait_for_search", 2, "decision.wait_for_search"),
    ("statustext.min_interval_s", 0, "statustext.min_interval_s"),
    ("statustext.repeat_interval_s", 0.5, "statustext.repeat_interval_s"),
    ("logs.tlog", "no/such/folder/x.tlog", "logs.tlog"),
    ("logs.missions_dir", "no/such/folder/missions", "logs.missions_dir"),
    ("vehicle.speed_tolerance_pct", -1, "vehicle.speed_tolerance_pct"),
    ("link.url", "udpin:127.0.0.1:5000:6000", "link.url"),
    ("threats_file", "missing.yaml", "threats_file"),
    ("typo_field", 1, "typo_field"),
]


@pytest.mark.parametrize(("dotted", "value", "field"), BAD,
                         ids=[f"{d}={v!r}" for d, v, _ in BAD])
def test_bad_value_names_its_field(tmp_path, dotted, value, field):
    if value == ".nan":
        value = math.nan
    path = write(tmp_path, with_(MINIMAL, dotted, value))
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert err.value.field == field, str(err.value)
    assert str(path) in str(err.value) and field in str(err.value)


def test_own_ids_must_differ_from_vehicle(tmp_path):
    data = with_(with_(MINIMAL, "link.compid", 1), "link.vehicle_compid", 1)
    with pytest.raises(ConfigError, match=r"link\.compid"):
        load_config(write(tmp_path, data))


def test_missing_required(tmp_path):
    for key in ("link", "vehicle", "region", "rcs"):
        data = {k: v for k, v in MINIMAL.items() if k != key}
        with pytest.raises(ConfigError, match="missing"):
            load_config(write(tmp_path, data))


def test_not_yaml_and_not_mapping(tmp_path):
    p = tmp_path / "x.yaml"
    p.write_text("link: [unclosed\n")
    with pytest.raises(ConfigError, match="valid YAML"):
        load_config(p)
    p.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="mapping"):
        load_config(p)
    with pytest.raises(ConfigError, match="readable"):
        load_config(tmp_path / "absent.yaml")


def test_signing_key_loaded_and_hidden(tmp_path):
    key = tmp_path / "k.key"
    key.write_bytes(bytes(range(32)))
    cfg = load_config(write(tmp_path, with_(MINIMAL, "link.signing",
                                            {"key_file": "k.key", "link_id": 7})))
    assert cfg.link.signing_key_file == key
    assert cfg.link.signing is not None and cfg.link.signing.key == bytes(range(32))
    assert cfg.link.signing.link_id == 7 and cfg.link.signing_link_id == 7
    assert bytes(range(32)).hex() not in repr(cfg)
    key.write_bytes(b"short")
    with pytest.raises(ConfigError) as err:
        load_config(write(tmp_path, with_(MINIMAL, "link.signing", {"key_file": "k.key"})))
    assert err.value.field == "link.signing.key_file"
    key.write_bytes(bytes(32))
    with pytest.raises(ConfigError) as err:
        load_config(write(tmp_path, with_(MINIMAL, "link.signing",
                                          {"key_file": "k.key", "link_id": 300})))
    assert err.value.field == "link.signing.link_id"


def test_paths_relative_to_the_config_file(tmp_path):
    (tmp_path / "logs").mkdir()
    data = with_(MINIMAL, "logs", {"tlog": "logs/link.tlog", "missions_dir": "logs/missions"})
    cfg = load_config(write(tmp_path, data))
    assert cfg.logs.tlog == tmp_path / "logs" / "link.tlog"
    assert cfg.logs.missions_dir == tmp_path / "logs" / "missions"
    assert not cfg.logs.missions_dir.exists()  # loading creates nothing


def test_threats_file(tmp_path):
    (tmp_path / "known.yaml").write_text(
        "templates:\n  radar: &radar {c1: 1.5, c2: 6.25e-18}\n"
        "threats:\n"
        "  - {id: T1, x_km: 8, y_km: 10, z_km: 0, <<: *radar}\n"
        "  - {id: T2, x_km: 3, y_km: 3, c1: 1.5, r50_km: 20}\n")
    cfg = load_config(write(tmp_path, with_(MINIMAL, "threats_file", "known.yaml")))
    assert [t.id for t in cfg.known_threats] == ["T1", "T2"]
    assert cfg.known_threats[1].c2 == pytest.approx(6.25e-18)
    assert cfg.threats_file == tmp_path / "known.yaml"


@pytest.mark.parametrize(("text", "field"), [
    ("threats:\n  - {id: T1, x_km: 8, y_km: 10, c1: 1.5, c2: -1.0}\n", "threats[0].c2"),
    ("threats:\n  - {id: T1, x_km: 80, y_km: 10, c1: 1.5, c2: 1.0e-18}\n", "threats[0]"),
    ("threats:\n  - {id: T1, x_km: 8, y_km: 1, c1: 1.5, c2: 1.0e-18}\n"
     "  - {id: T1, x_km: 9, y_km: 1, c1: 1.5, c2: 1.0e-18}\n", "threats[1].id"),
    ("threats:\n  - {id: T4, x_km: 8, y_km: 1, c1: 1.5, c2: 1.0e-18, kind: popup,\n"
     "     trigger: {at_time_s: 5}}\n", "threats[0].kind"),
    ("origin: {lat_deg: 1, lon_deg: 2}\nthreats: []\n", "origin"),
])
def test_bad_threats_file_names_file_and_field(tmp_path, text, field):
    (tmp_path / "known.yaml").write_text(text)
    from stealth_onboard.scenario import Region

    with pytest.raises(ConfigError) as err:
        load_threats_file(tmp_path / "known.yaml", Region((0, 25), (0, 25), (0, 3)))
    assert err.value.field == field
    with pytest.raises(ConfigError) as err:
        load_config(write(tmp_path, with_(MINIMAL, "threats_file", "known.yaml")))
    assert err.value.field == "threats_file" and field in str(err.value)


def test_planner_options_are_the_planners_typed_options(tmp_path):
    """planner.options -> the planner's options object, field by field; build_planner hands
    it over whole (``options=``), refined as planner.refine says."""
    cfg = load_config(write(tmp_path, with_(MINIMAL, "planner.options",
                                            {"horizon": 3, "step_rule": {"min_km": 3}})))
    assert cfg.planner.options == dataclasses.replace(IMPROVED, horizon=3,
                                                      step_rule=StepRule(min_km=3.0))
    paper = load_config(write(tmp_path, with_(
        MINIMAL, "planner", {"name": "improved-astar-paper", "options": {"horizon": 2}})))
    assert paper.planner.options == dataclasses.replace(PAPER, horizon=2)
    dstar = load_config(write(tmp_path, with_(MINIMAL, "planner", {"name": "dstar"})))
    assert dstar.planner.options == DStarOptions()
    seen = {}

    def factory(name, **kw):
        seen.update(kw, name=name)
        return "planner"

    planner = build_planner(cfg, factory)  # refined by default (planner.refine.enabled)
    assert planner.inner == "planner" and planner.plan_share == 0.75
    assert seen == {"name": "improved-astar", "options": cfg.planner.options}
    off = load_config(write(tmp_path, with_(MINIMAL, "planner.refine", {"enabled": False})))
    assert build_planner(off, factory) == "planner"
    built = build_planner(cfg).inner  # the real registry
    assert isinstance(built.options, ImprovedAStarOptions) and built.horizon == 3
    assert built.step_rule.min_km == 3.0


def test_one_detection_limit_and_one_peak_trade_off(tmp_path):
    """decision.unsafe_p_net follows planner.weights.p_limit (P_c) unless set; the peak
    trade-off is planner.weights.peak_rate only."""
    cfg = load_config(write(tmp_path, MINIMAL))
    assert cfg.planner.weights.p_limit == cfg.decision.unsafe_p_net == HIGH_DETECTION == 0.4
    low = load_config(write(tmp_path, with_(MINIMAL, "planner.weights", {"p_limit": 0.3})))
    assert low.decision.unsafe_p_net == 0.3
    both = with_(with_(MINIMAL, "planner.weights", {"p_limit": 0.3}),
                 "decision.unsafe_p_net", 0.5)
    assert load_config(write(tmp_path, both)).decision.unsafe_p_net == 0.5
    rate = load_config(write(tmp_path, with_(MINIMAL, "planner.weights", {"peak_rate": 5})))
    assert rate.planner.weights.peak_rate == 5.0
    off = load_config(write(tmp_path, with_(MINIMAL, "planner.weights", {"popup_margin": 0})))
    assert off.planner.weights.popup_margin == 0.0
    with pytest.raises(ConfigError, match=r"planner\.weights\.peak_rate"):
        load_config(write(tmp_path, with_(MINIMAL, "decision.peak_weight", 20)))


def test_report_bounds_made_in_code_are_checked():
    from stealth_onboard.daemon.config import ReportBounds

    with pytest.raises(ValueError, match="seq_scope"):
        ReportBounds(seq_scope="global")
    with pytest.raises(ValueError, match="c1"):
        ReportBounds(c1=(2.0, 1.0))
    with pytest.raises(ValueError):
        ReportBounds(max_threats=0)


def test_planner_weights(tmp_path):
    from stealth_onboard.planning.weights import CostWeights

    cfg = load_config(write(tmp_path, with_(MINIMAL, "planner.weights",
                                            {"p_limit": 0.3, "peak": 800})))
    assert cfg.planner.weights == CostWeights(p_limit=0.3, peak=800.0)
    assert load_config(write(tmp_path, MINIMAL)).planner.weights == CostWeights()
    with pytest.raises(ConfigError, match=r"planner\.weights\.p_limt"):
        load_config(write(tmp_path, with_(MINIMAL, "planner.weights", {"p_limt": 0.3})))
    with pytest.raises(ConfigError, match=r"planner\.weights\.threat: expected a number >= 0"):
        load_config(write(tmp_path, with_(MINIMAL, "planner.weights", {"threat": -1})))


def test_a_work_budget_is_its_time_on_the_stated_machine(tmp_path):
    cfg = load_config(write(tmp_path, with_(MINIMAL, "cycle", {
        "budget_work": 150000, "work_units_per_ms": 1000.0})))
    c = cfg.cycle
    assert c.budget_work == 150000 and c.work_units_per_ms == 1000.0
    assert c.budget_ms == pytest.approx(150.0) and c.budget_s == pytest.approx(0.15)
    assert load_config(write(tmp_path, MINIMAL, "plain.yaml")).cycle.budget_work is None
