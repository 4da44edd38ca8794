"""C2 scene supportiveness and conservative evidence qualification (`sec:c2`)."""

from __future__ import annotations

import dataclasses

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.perception.qualification import (
    QualificationConfig,
    QualificationReason,
    normalize_phrase,
    phrases_match,
    qualify,
    scene_supportiveness,
)
from companion.types import DistanceBand, MatchType, ParseStatus, SemanticRole, TargetCue, ViewObservation

CFG = QualificationConfig()
RANK = {MatchType.NONE: 0, MatchType.WEAK_CONTEXTUAL: 1, MatchType.STRONG_SEMANTIC: 2, MatchType.EXACT: 3}

HYDRANT = TargetCue(
    target_name="fire hydrant",
    discriminative_attributes=("red", "small"),
    parts=("cap", "nozzle"),
    supportive_contexts=("sidewalk", "street", "parking lot"),
    suppressive_contexts=("toy store", "playground", "indoor"),
    confusers=("red mailbox", "traffic cone"),
    verification_cues=("red body", "side nozzles", "bolted cap"),
)


def well_supported(**changes: object) -> ViewObservation:
    base = ViewObservation(
        view="front",
        match=MatchType.EXACT,
        confidence=0.9,
        band=DistanceBand.NEAR,
        role=SemanticRole.CANONICAL_TARGET,
        stop_ready=True,
        scene_categories=("Sidewalks",),
        visible_objects=("parking_lot", "trees"),
        verification_cues_met=("red body", "side nozzles", "bolted cap"),
        target_point_uv=(0.5, 0.6),
    )
    return dataclasses.replace(base, **changes)  # type: ignore[arg-type]


def run(obs: ViewObservation, cue: TargetCue | None = HYDRANT) -> ViewObservation:
    return qualify(obs, cue, CFG, scene_supportiveness(obs, cue, CFG))


# -- tolerant matching ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("a", "b"),
    [
        ("Parking Lots", "parking_lot"),
        ("trees", "tree"),
        ("benches", "Bench"),
        ("buses", "bus"),
        ("houses", "house"),
        ("boxes", "box"),
        ("bodies of water", "body-of-water"),
        ("sidewalk", "concrete sidewalk"),
    ],
)
def test_phrases_match_tolerantly(a: str, b: str) -> None:
    assert phrases_match(a, b)
    assert phrases_match(b, a)


@pytest.mark.parametrize(
    ("a", "b"), [("park", "parking lot"), ("grass", "glass"), ("street", ""), ("bus", "bush")]
)
def test_phrases_do_not_match_different_words(a: str, b: str) -> None:
    assert not phrases_match(a, b)


def test_normalize_keeps_words_not_in_plural_form() -> None:
    assert normalize_phrase("grass") == normalize_phrase("Grass")
    assert normalize_phrase("bus") == normalize_phrase("Buses")


# -- eta ---------------------------------------------------------------------------------------------


def test_eta_neutral_without_cue_or_known_context() -> None:
    unknown = ViewObservation(view="front", scene_categories=("moon surface",), visible_objects=("crater",))
    assert scene_supportiveness(unknown, HYDRANT, CFG) == pytest.approx(CFG.neutral_eta)
    assert scene_supportiveness(well_supported(), None, CFG) == pytest.approx(CFG.neutral_eta)
    assert scene_supportiveness(ViewObservation(view="left"), HYDRANT, CFG) == pytest.approx(CFG.neutral_eta)


def test_eta_rises_with_support_and_falls_with_suppression() -> None:
    neutral = scene_supportiveness(ViewObservation(view="front"), HYDRANT, CFG)
    one = scene_supportiveness(ViewObservation(view="front", scene_categories=("street",)), HYDRANT, CFG)
    two = scene_supportiveness(
        ViewObservation(view="front", scene_categories=("street",), visible_objects=("Sidewalks",)),
        HYDRANT,
        CFG,
    )
    bad = scene_supportiveness(ViewObservation(view="front", scene_categories=("playgrounds",)), HYDRANT, CFG)
    worse = scene_supportiveness(
        ViewObservation(view="front", scene_categories=("playground", "Indoor")), HYDRANT, CFG
    )
    assert neutral < one < two <= 1.0
    assert 0.0 <= worse < bad < neutral


def test_eta_counts_distinct_contexts_not_repetitions() -> None:
    once = ViewObservation(view="front", scene_categories=("street",))
    many = ViewObservation(view="front", scene_categories=("street", "streets"), visible_objects=("Street",))
    assert scene_supportiveness(once, HYDRANT, CFG) == pytest.approx(scene_supportiveness(many, HYDRANT, CFG))


phrases = st.sampled_from(
    [
        "street",
        "Sidewalks",
        "parking_lot",
        "playground",
        "toy stores",
        "indoor",
        "tree",
        "car",
        "red body",
        "side nozzle",
        "bolted caps",
        "grass",
        "",
    ]
)
cues = st.builds(
    TargetCue,
    target_name=st.just("target"),
    supportive_contexts=st.lists(phrases, max_size=4).map(tuple),
    suppressive_contexts=st.lists(phrases, max_size=4).map(tuple),
    verification_cues=st.lists(phrases, max_size=4).map(tuple),
)
observations = st.builds(
    ViewObservation,
    view=st.sampled_from(["front", "left", "right", "down"]),
    match=st.sampled_from(list(MatchType)),
    confidence=st.floats(0.0, 1.0),
    band=st.sampled_from(list(DistanceBand)),
    role=st.sampled_from(list(SemanticRole)),
    stop_ready=st.booleans(),
    scene_categories=st.lists(phrases, max_size=4).map(tuple),
    visible_objects=st.lists(phrases, max_size=4).map(tuple),
    verification_cues_met=st.lists(phrases, max_size=4).map(tuple),
    parse_status=st.sampled_from(list(ParseStatus)),
)
configs = st.builds(
    QualificationConfig,
    neutral_eta=st.floats(0.0, 1.0),
    eta_prior_strength=st.floats(0.1, 5.0),
    supportive_weight=st.floats(0.0, 3.0),
    suppressive_weight=st.floats(0.0, 3.0),
)


@settings(max_examples=200, deadline=None)
@given(obs=observations, cue=st.none() | cues, config=configs)
def test_eta_bounded(obs: ViewObservation, cue: TargetCue | None, config: QualificationConfig) -> None:
    assert 0.0 <= scene_supportiveness(obs, cue, config) <= 1.0


@settings(max_examples=200, deadline=None)
@given(obs=observations, cue=cues, extra=phrases)
def test_eta_monotone_in_supportive_and_suppressive_context(
    obs: ViewObservation, cue: TargetCue, extra: str
) -> None:
    base = scene_supportiveness(obs, cue, CFG)
    more = dataclasses.replace(obs, visible_objects=(*obs.visible_objects, extra))
    only_support = dataclasses.replace(cue, suppressive_contexts=())
    only_suppress = dataclasses.replace(cue, supportive_contexts=())
    assert scene_supportiveness(more, only_support, CFG) >= scene_supportiveness(obs, only_support, CFG)
    assert scene_supportiveness(more, only_suppress, CFG) <= scene_supportiveness(obs, only_suppress, CFG)
    assert 0.0 <= base <= 1.0


# -- qualification: never upgrades -------------------------------------------------------------------


@settings(max_examples=300, deadline=None)
@given(obs=observations, cue=st.none() | cues, eta=st.floats(0.0, 1.0))
def test_qualification_never_strengthens(obs: ViewObservation, cue: TargetCue | None, eta: float) -> None:
    out = qualify(obs, cue, CFG, eta)
    assert RANK[out.match] <= RANK[obs.match]
    assert out.stop_ready <= obs.stop_ready
    assert out.confidence == obs.confidence
    assert out.band == obs.band
    assert out.raw_match == obs.match
    if out.match != obs.match:
        assert out.match is MatchType.WEAK_CONTEXTUAL
        assert not out.stop_ready
        assert out.qualification
    if obs.role is not SemanticRole.CANONICAL_TARGET:
        assert out.role == obs.role
    # The only fields qualification may touch.
    keep = ("match", "role", "stop_ready", "raw_match", "qualification")
    assert dataclasses.replace(out, **{f: getattr(obs, f) for f in keep}) == obs


@settings(max_examples=200, deadline=None)
@given(obs=observations, cue=st.none() | cues, eta=st.floats(0.0, 1.0))
def test_qualification_idempotent(obs: ViewObservation, cue: TargetCue | None, eta: float) -> None:
    once = qualify(obs, cue, CFG, eta)
    assert qualify(once, cue, CFG, eta) == once


# -- qualification: each condition on a hand-made case -----------------------------------------------


def test_well_supported_exact_claim_untouched() -> None:
    obs = well_supported()
    out = run(obs)
    assert out == dataclasses.replace(obs, raw_match=MatchType.EXACT)
    assert out.qualification == ()


def test_scene_context_conflict() -> None:
    obs = well_supported(scene_categories=("Toy Stores", "indoor"), visible_objects=("shelves",))
    out = run(obs)
    assert out.qualification == (QualificationReason.SCENE_CONTEXT_CONFLICT,)
    assert out.match is MatchType.WEAK_CONTEXTUAL
    assert out.role is SemanticRole.AMBIGUOUS
    assert not out.stop_ready
    assert out.raw_match is MatchType.EXACT


def test_scene_conflict_when_suppressive_dominates_despite_eta() -> None:
    # One supportive, two suppressive: dominated even when the caller's eta is high.
    obs = well_supported(scene_categories=("street", "playground", "indoor"), visible_objects=())
    out = qualify(obs, HYDRANT, CFG, eta=0.9)
    assert QualificationReason.SCENE_CONTEXT_CONFLICT in out.qualification


def test_scene_conflict_from_low_eta() -> None:
    out = qualify(well_supported(), HYDRANT, CFG, eta=CFG.eta_conflict_threshold - 0.01)
    assert out.qualification == (QualificationReason.SCENE_CONTEXT_CONFLICT,)


def test_insufficient_core_verification_exact_needs_more_than_strong() -> None:
    # Four verification cues: exact needs all of them, strong semantic three.
    cue = dataclasses.replace(HYDRANT, verification_cues=(*HYDRANT.verification_cues, "chained caps"))
    three_of_four = HYDRANT.verification_cues
    exact = run(well_supported(verification_cues_met=three_of_four), cue)
    assert exact.qualification == (QualificationReason.INSUFFICIENT_CORE_VERIFICATION,)
    assert exact.match is MatchType.WEAK_CONTEXTUAL
    strong = run(well_supported(match=MatchType.STRONG_SEMANTIC, verification_cues_met=three_of_four), cue)
    assert strong.match is MatchType.STRONG_SEMANTIC
    assert strong.qualification == ()
    two = run(well_supported(match=MatchType.STRONG_SEMANTIC, verification_cues_met=three_of_four[:2]), cue)
    assert two.qualification == (QualificationReason.INSUFFICIENT_CORE_VERIFICATION,)


@pytest.mark.parametrize(
    "role", [SemanticRole.COMPONENT, SemanticRole.ADJACENT_OBJECT, SemanticRole.AMBIGUOUS]
)
def test_part_whole_mismatch(role: SemanticRole) -> None:
    out = run(well_supported(role=role))
    assert out.qualification == (QualificationReason.PART_WHOLE_MISMATCH,)
    assert out.match is MatchType.WEAK_CONTEXTUAL
    assert out.role is role
    assert not out.stop_ready


def test_ambiguous_role_can_be_allowed_by_config() -> None:
    cfg = QualificationConfig(ambiguous_role_is_mismatch=False)
    obs = well_supported(role=SemanticRole.AMBIGUOUS)
    assert qualify(obs, HYDRANT, cfg, 0.8).match is MatchType.EXACT


def test_all_failures_are_reported() -> None:
    obs = well_supported(
        role=SemanticRole.COMPONENT,
        scene_categories=("indoor",),
        visible_objects=(),
        verification_cues_met=(),
    )
    assert set(run(obs).qualification) == set(QualificationReason) - {
        QualificationReason.STOP_WITHOUT_TARGET_CLAIM
    }


def test_without_cue_only_part_whole_applies() -> None:
    poor = well_supported(scene_categories=("indoor",), visible_objects=(), verification_cues_met=())
    assert run(poor, cue=None).match is MatchType.EXACT
    assert run(well_supported(role=SemanticRole.COMPONENT), cue=None).qualification == (
        QualificationReason.PART_WHOLE_MISMATCH,
    )


def test_weak_claims_pass_but_lose_stop_readiness() -> None:
    weak = well_supported(match=MatchType.WEAK_CONTEXTUAL, scene_categories=("indoor",))
    out = run(weak)
    assert out.match is MatchType.WEAK_CONTEXTUAL
    assert not out.stop_ready
    assert out.qualification == (QualificationReason.STOP_WITHOUT_TARGET_CLAIM,)
    quiet = run(ViewObservation(view="left"))
    assert quiet == dataclasses.replace(ViewObservation(view="left"), raw_match=MatchType.NONE)


def test_config_rejects_exact_looser_than_strong() -> None:
    with pytest.raises(ValueError, match="min_verification_share_exact"):
        QualificationConfig(min_verification_share_exact=0.2, min_verification_share_strong=0.5)
