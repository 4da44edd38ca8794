"""BeliefConfig validation: the admission sets and the bounded prior cannot be configured away."""

from __future__ import annotations

import pytest

from companion.belief.config import BeliefConfig, FusionLambda
from companion.config import ConfigError, MissionConfig, parse_config
from companion.configbase import MatchWeights


def test_defaults_are_valid_and_loadable_from_a_mission_mapping() -> None:
    cfg = parse_config(
        MissionConfig, {"method": {"belief": {"gamma": 0.9, "hotspot_sectors": 12}}}, "test.yaml"
    )
    assert cfg.method.belief.gamma == 0.9 and cfg.method.belief.hotspot_sectors == 12


@pytest.mark.parametrize(
    "overrides",
    [
        {"scene_prior_weight": 0.4},  # reaches alpha_I(weak_contextual)
        {"alpha_evidence": MatchWeights(exact=1.0, strong_semantic=0.8, weak_contextual=0.2)},
        {"alpha_intuition": MatchWeights(exact=1.0, strong_semantic=0.8, weak_contextual=0.4, none=0.1)},
        {"gating_present_peak": 0.6, "gating_sufficient_peak": 0.5},
        {"fusion_lambda": {"missing": 0.0, "sparse": 0.8, "sufficient": 0.5}},
    ],
)
def test_inconsistent_settings_are_rejected(overrides: dict[str, object]) -> None:
    with pytest.raises(ValueError):
        BeliefConfig.model_validate(overrides)


def test_errors_name_the_field() -> None:
    with pytest.raises(ConfigError, match=r"method\.belief\.gama: unknown field"):
        parse_config(MissionConfig, {"method": {"belief": {"gama": 0.9}}}, "test.yaml")


def test_fusion_lambda_per_gating_state() -> None:
    lam = FusionLambda(missing=0.0, sparse=0.4, sufficient=0.9)
    assert (lam.of("missing"), lam.of("sparse"), lam.of("sufficient")) == (0.0, 0.4, 0.9)
