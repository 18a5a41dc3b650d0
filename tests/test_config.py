"""SimulationConfig validation (ersim.config)."""

import math

import pytest
from pydantic import ValidationError

from ersim.config import CLOSE_PACKING_AREA_FRACTION, SimulationConfig
from ersim.electro import beta_from_eps_ratio


def test_defaults_are_the_papers_case():
    c = SimulationConfig()
    assert (c.n_particles, c.area_fraction, c.eps_ratio, c.sheet_spacing) == (25, 0.4, 4.0, 16.0)
    assert beta_from_eps_ratio(c.eps_ratio) == 0.5  # (4 - 1) / (4 + 2)
    assert c.mason_number == math.inf and not c.has_field
    assert c.contact_gap == 1e-6


def test_a_stored_config_without_contact_gap_is_the_default_floor():
    """Results files written before contact_gap was a config field resume as the 1e-6 floor they ran with."""
    old = '{"mason": 0.0001, "seed": 1, "initial": "chained"}'
    assert (
        SimulationConfig.model_validate_json(old).canonical_json()
        == SimulationConfig(mason=1e-4, seed=1, initial="chained", contact_gap=1e-6).canonical_json()
    )


def test_mason_forms():
    assert SimulationConfig(mason=1e-3).mason_number == 1e-3
    assert SimulationConfig(mason="Inf").mason == "inf"
    for bad in (0, -1, "fast", float("nan"), True):
        with pytest.raises(ValidationError, match="mason"):
            SimulationConfig(mason=bad)


def test_bad_configs_name_the_field():
    cases = [
        ({"n_particles": 0}, "n_particles"),
        ({"area_fraction": 0.95}, "close packing"),
        ({"area_fraction": CLOSE_PACKING_AREA_FRACTION}, "close packing"),
        ({"unknown_field": 1}, "unknown_field"),
        ({"eps_ratio": -2}, "eps_ratio"),
        ({"mason": 1e-2, "eps_ratio": 1.0}, "not polarised"),
        ({"duration": 1.0, "output_interval": 2.0}, "output_interval"),
        ({"n_particles": 2, "initial_positions": [[0, 0, 0]]}, "initial_positions"),
        ({"mason": 1e-2, "near_field": True, "eps_ratio": 100.0}, "near_field"),
        ({"contact_gap": 0.0}, "contact_gap"),
        ({"contact_gap": 0.1}, "contact_gap"),
    ]
    for kwargs, message in cases:
        with pytest.raises(ValidationError, match=message):
            SimulationConfig(**kwargs)


def test_hash_is_canonical():
    a = SimulationConfig(mason=1e-2, seed=3)
    b = SimulationConfig.model_validate_json('{"seed": 3, "mason": 0.01}')
    assert a.config_hash() == b.config_hash()
    assert a.config_hash() != SimulationConfig(mason=1e-2, seed=4).config_hash()


def test_near_field_range_matches_the_two_sphere_tables():
    from ersim.config import NEAR_FIELD_EPS_RANGE
    from ersim.electro.two_sphere import EPS_RATIO_MAX, EPS_RATIO_MIN

    assert NEAR_FIELD_EPS_RANGE == (EPS_RATIO_MIN, EPS_RATIO_MAX)
