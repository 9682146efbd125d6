"""Planner option objects: frozen, typed, checked field by field; the presets are the two
variants; keyword overrides and whole objects build the same planner."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from stealth_onboard.planning.dstar import DStar, DStarOptions
from stealth_onboard.planning.improved_astar import (
    IMPROVED,
    PAPER,
    ImprovedAStar,
    ImprovedAStarOptions,
)
from stealth_onboard.planning.options import OptionError, check_field, options_from
from stealth_onboard.planning.refine import RefineParams
from stealth_onboard.planning.registry import ALGORITHMS, default_options, make_planner
from stealth_onboard.planning.sas import SasOptions, SparseAStar
from stealth_onboard.planning.steps import StepRule


def test_presets_are_the_variants_as_documented():
    assert ImprovedAStarOptions() == IMPROVED
    paper = {f: getattr(PAPER, f) for f in ("step_km", "turns_deg", "climbs_km", "climb_depth",
                                            "glide_deg", "beam_width", "initial_h", "trials",
                                            "retry", "start_turn", "peak_rate", "fine_step")}
    assert paper == dict(step_km=3.0, turns_deg=(-60.0, -30.0, 0.0, 30.0, 60.0),
                         climbs_km=(0.0,), climb_depth=4, glide_deg=10.0, beam_width=None,
                         initial_h="admissible", trials=1, retry="always",
                         start_turn="waypoint", peak_rate=0.0, fine_step=None)
    assert PAPER.retry_budget == math.inf and IMPROVED.retry_budget == 2.0
    # the planner is what its options say, attribute by attribute
    for variant, opts in (("paper", PAPER), ("improved", IMPROVED)):
        p = ImprovedAStar(variant)
        assert p.options is opts
        assert (p.horizon, p.beam_width, p.trials, p.peak_rate, p.initial_h) == (
            opts.horizon, opts.beam_width, opts.trials, opts.peak_rate, opts.initial_h)
    with pytest.raises(dataclasses.FrozenInstanceError):
        IMPROVED.horizon = 3  # type: ignore[misc]


def test_overrides_and_whole_objects_build_the_same_planner():
    a = ImprovedAStar("paper", horizon=3, turns_deg=[-30, 0, 30])
    b = ImprovedAStar("paper", options=dataclasses.replace(PAPER, horizon=3,
                                                           turns_deg=(-30.0, 0.0, 30.0)))
    assert a.options == b.options and a.options.turns_deg == (-30.0, 0.0, 30.0)
    assert a.turns.tolist() == pytest.approx([math.radians(t) for t in (-30, 0, 30)])
    via = make_planner("improved-astar-paper", options=b.options)
    assert via.options == b.options and via.name == "improved-astar-paper"
    assert ImprovedAStar(step_rule={"min_km": 3}).step_rule == StepRule(min_km=3.0)
    assert SparseAStar(n_headings=5).options == SasOptions(n_headings=5)
    assert DStar(res_xy_km=2).options == DStarOptions(res_xy_km=2.0)


BAD = [
    (ImprovedAStar, {"warp": 9}, "warp"),
    (ImprovedAStar, {"horizon": 0}, "horizon"),
    (ImprovedAStar, {"horizon": 2.5}, "horizon"),
    (ImprovedAStar, {"omega": 1.5}, "omega"),
    (ImprovedAStar, {"peak_rate": -1.0}, "peak_rate"),
    (ImprovedAStar, {"fine_step": 1.0}, "fine_step"),
    (ImprovedAStar, {"climbs_km": (0.5,)}, "climbs_km"),
    (ImprovedAStar, {"turns_deg": "many"}, "turns_deg"),
    (ImprovedAStar, {"step_km": -3}, "step_km"),
    (ImprovedAStar, {"beam_width": True}, "beam_width"),
    (ImprovedAStar, {"trials": 0}, "trials"),
    (ImprovedAStar, {"initial_h": "exact"}, "initial_h"),
    (ImprovedAStar, {"step_rule": {"turn_levels": 0}}, "step_rule.turn_levels"),
    (ImprovedAStar, {"step_rule": {"typo": 1}}, "step_rule.typo"),
    (SparseAStar, {"rho_deg": 180}, "rho_deg"),
    (SparseAStar, {"n_headings": 0}, "n_headings"),
    (SparseAStar, {"horizon": 3}, "horizon"),
    (DStar, {"horizontal": 12}, "horizontal"),
    (DStar, {"res_xy_km": 0}, "res_xy_km"),
    (RefineParams, {"min_step_km": 1.0}, "min_step_km"),
    (StepRule, {"min_km": 3.0, "max_km": 2.0}, "max_km"),
]


@pytest.mark.parametrize(("make", "kw", "field"), BAD,
                         ids=[f"{m.__name__}-{f}" for m, _, f in BAD])
def test_a_bad_or_unknown_option_is_an_error_naming_it(make, kw, field):
    with pytest.raises(OptionError) as err:
        make(**kw)
    assert err.value.field == field, str(err.value)
    assert str(err.value).startswith(f"{field}: expected ")
    cls = _OPTIONS.get(make)
    if cls is not None and field in {f.name for f in dataclasses.fields(cls)}:
        # the object itself, made or replaced in code, checks the same field
        with pytest.raises(OptionError, match=f"^{field}: "):
            cls(**kw)
        with pytest.raises(OptionError, match=f"^{field}: "):
            dataclasses.replace(cls(), **kw)


_OPTIONS = {ImprovedAStar: ImprovedAStarOptions, SparseAStar: SasOptions, DStar: DStarOptions}


def test_the_objects_store_typed_values():
    o = ImprovedAStarOptions(climbs_km=[0, 1], horizon=3.0, step_rule={"min_km": 3})
    assert o.climbs_km == (0.0, 1.0) and type(o.horizon) is int
    assert o.step_rule == StepRule(min_km=3.0)
    arr = ImprovedAStarOptions(turns_deg=np.array([-30.0, 0.0, 30.0]))  # any sequence of numbers
    assert arr.turns_deg == (-30.0, 0.0, 30.0)


def test_fields_are_checked_one_at_a_time_against_each_planners_options():
    """What the daemon's configuration does with planner.options: each name and value on its
    own, against the chosen planner's preset."""
    for name in ALGORITHMS:
        base = default_options(name)
        assert options_from(base, {}) == base
    assert check_field(ImprovedAStarOptions, "climbs_km", [0, 1]) == (0.0, 1.0)
    assert check_field(ImprovedAStarOptions, "step_km", "auto") == "auto"
    assert check_field(ImprovedAStarOptions, "retry_budget", math.inf) == math.inf
    with pytest.raises(OptionError, match=r"^cell_km: "):
        check_field(ImprovedAStarOptions, "cell_km", math.nan)
    paper = options_from(default_options("improved-astar-paper"), {"horizon": 2})
    assert paper == dataclasses.replace(PAPER, horizon=2)
    with pytest.raises(OptionError, match=r"^res_xy_km: "):
        options_from(default_options("dstar"), {"res_xy_km": "fine"})
