"""Profile files: the shipped numbers are the ones the issue fixed; loading errors name the field."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml

from companion.config import ConfigError
from sim.observer import available_profiles, load_profile
from sim.observer.config import PROFILES_DIR


def test_shipped_profiles_load() -> None:
    assert set(available_profiles()) >= {"vlm-default", "oracle"}
    for name in available_profiles():
        assert load_profile(name).name == name


def test_vlm_default_numbers_are_the_issue_numbers() -> None:
    p = load_profile("vlm-default")
    d = p.detection
    assert (d.min_size_deg, d.full_size_deg, d.max_probability) == (0.5, 4.0, 0.9)
    assert d.scale_by_visible_fraction and d.exact_share == 0.6 and d.confidence == (0.6, 0.95)
    assert (d.cues_met_probability, d.cue_visible_fraction) == (0.85, 0.5)
    assert d.cues_met_probability_partial < d.cues_met_probability
    c = p.confusers
    assert (c.min_size_deg, c.strong_probability, c.exact_probability) == (1.0, 0.25, 0.05)
    assert c.confidence == (0.5, 0.85) and c.cues_unmet_probability == 0.8
    assert (p.component.below_visible_fraction, p.component.probability) == (0.3, 0.5)
    assert p.context.weak_probability == 0.5
    assert p.band.source == "apparent_size" and p.band.big_too_near_probability == 0.4
    assert (p.band.bands.near_m[1], p.band.bands.mid_m[1]) == (15.0, 40.0)
    assert p.hallucination.probability == 0.02


def test_detection_ramp() -> None:
    d = load_profile("vlm-default").detection
    assert d.probability(0.49, 1.0) == 0.0
    assert d.probability(0.5, 1.0) == 0.0
    assert d.probability(2.25, 1.0) == pytest.approx(0.45)
    assert d.probability(4.0, 1.0) == pytest.approx(0.9)
    assert d.probability(30.0, 0.5) == pytest.approx(0.45)
    oracle = load_profile("oracle").detection
    assert oracle.probability(0.5, 0.1) == 1.0
    assert oracle.probability(0.49, 1.0) == 0.0
    assert oracle.probability(5.0, 0.09) == 0.0


def _write_variant(tmp_path: Path, edit: Callable[[dict[str, Any]], object]) -> Path:
    data = yaml.safe_load((PROFILES_DIR / "vlm-default.yaml").read_text())
    edit(data)
    path = tmp_path / "variant.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize(
    ("edit", "expected"),
    [
        (lambda d: d["detection"].update(min_size_degs=0.5), "detection.min_size_degs: unknown field"),
        (lambda d: d["detection"].update(max_probability=1.5), "detection.max_probability"),
        (lambda d: d["confusers"].pop("confidence"), "confusers.confidence: Field required"),
        (lambda d: d["detection"].update(confidence=[0.9, 0.6]), "detection.confidence"),
        (lambda d: d["band"].update(source="depth"), "band.source"),
        (lambda d: d["band"]["typical_diameter_m"].update(big=-1), "band.typical_diameter_m.big"),
        (
            lambda d: d["detection"].update(full_size_deg=0.1),
            "full_size_deg must be >= detection.min_size_deg",
        ),
        (
            lambda d: d["confusers"].update(exact_probability=0.9),
            "exact_probability + confusers.strong_probability",
        ),
    ],
)
def test_loading_errors_name_the_field(
    tmp_path: Path, edit: Callable[[dict[str, Any]], object], expected: str
) -> None:
    path = _write_variant(tmp_path, edit)
    with pytest.raises(ConfigError) as err:
        load_profile(path)
    assert expected in str(err.value)
    assert str(path) in str(err.value)


def test_unknown_profile_name_lists_the_available_ones() -> None:
    with pytest.raises(ConfigError, match=r"available: .*oracle.*vlm-default"):
        load_profile("vlm-defualt")


def test_missing_file_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="no such file"):
        load_profile(tmp_path / "absent.yaml")


def test_a_profile_extends_another_field_by_field(tmp_path: Path) -> None:
    harsh, base = load_profile("vlm-harsh"), load_profile("vlm-realistic")
    assert harsh.realism is not None and base.realism is not None
    assert harsh.realism.recall.mid_px > base.realism.recall.mid_px
    assert harsh.realism.latent.persistence > base.realism.latent.persistence
    # What it does not state is the base's, nested fields included.
    assert harsh.realism.recall.min_px == base.realism.recall.min_px
    assert harsh.detection == base.detection and harsh.band == base.band
    bad = tmp_path / "bad.yaml"
    bad.write_text("extends: no-such-profile\nname: bad\n")
    with pytest.raises(ConfigError, match="extends: no packaged profile 'no-such-profile'"):
        load_profile(bad)
