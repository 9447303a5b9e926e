"""The protocol schema, the shipped protocols and the loader's problem locations."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest
from typer.testing import CliRunner

from backend.cli import app
from backend.envs.scenarios import scenario_order, shuffle_generator, williams_square
from backend.querying import RepeatRule
from backend.server.protocol import (
    ProtocolError,
    load_protocol,
    parse_protocol,
    protocol_json_schema_text,
)
from backend.server.settings import PROJECT_ROOT

PROTOCOLS = PROJECT_ROOT / "study_protocols"

VALID = textwrap.dedent(
    """\
    slug: tiny
    title: Tiny study
    conditions:
      - {id: ours, method: evoi, c: 0.05}
      - {id: rand, method: random, p: 0.2}
    episodes: {per_condition: 2, duration_s: 10, seeds: [1, 2]}
    consent: {text: Please agree.}
    block_survey:
      title: About this car
      items:
        - {id: drove_well, kind: likert, text: It drove well.}
    """
)


def problems_of(text: str) -> list[tuple[int | None, str, str]]:
    with pytest.raises(ProtocolError) as caught:
        parse_protocol(text, source="study.yaml")
    return [(problem.line, problem.location, problem.message) for problem in caught.value.problems]


def test_paper_protocol_matches_the_paper() -> None:
    protocol = load_protocol(PROTOCOLS / "paper_driving_study.yaml").protocol
    # The paper's methods and beta; the parameters are calibrated for our Q scale (analysis/results/driving),
    # so only Random's probability stays comparable to the paper's p = 0.2 (the same number of queries).
    assert [(c.method, c.beta) for c in protocol.conditions] == [
        ("evoi", 10.0),
        ("uncertainty", 10.0),
        ("random", 10.0),
    ]
    assert all(c.parameter > 0 for c in protocol.conditions)
    assert protocol.conditions[2].parameter == pytest.approx(0.2, abs=0.05)
    assert all(c.repeat_rule is RepeatRule.EXCLUDE for c in protocol.conditions)
    assert protocol.episodes.per_condition == 5
    assert protocol.episodes.duration_s == 40
    assert [protocol.seeds_for(i) for i in range(3)] == [[1, 2, 3, 4, 5]] * 3
    assert protocol.episodes.countdown_s == 5
    assert [item.id for item in protocol.block_survey.items] == [
        "important_points",
        "reasonable_options",
        "intelligent_questions",
        "adapted_well",
        "drove_well",
    ]
    assert all(item.kind == "likert" and item.points == 7 for item in protocol.block_survey.items)
    pre = {item.id: item for item in protocol.pre_survey.items}
    assert (pre["preferred_speed_m_s"].min, pre["preferred_speed_m_s"].max) == (20, 30)
    assert {option.value for option in pre["priority"].options} == {"lane", "speed"}


def test_demo_protocol_takes_about_three_minutes() -> None:
    protocol = load_protocol(PROTOCOLS / "demo.yaml").protocol
    assert protocol.episodes.per_condition == 1
    assert len(protocol.conditions) == 3
    assert 45 <= protocol.driving_time_s() <= 120  # the rest of the three minutes goes to the surveys


def test_committed_json_schema_is_current() -> None:
    committed = (PROTOCOLS / "protocol.schema.json").read_text(encoding="utf-8")
    assert committed == protocol_json_schema_text(), (
        "run: interject protocol schema --out study_protocols/protocol.schema.json"
    )


def test_sha256_is_of_the_exact_text() -> None:
    first = parse_protocol(VALID)
    second = parse_protocol(VALID + "# a comment changes the stored text\n")
    assert first.protocol == second.protocol
    assert first.sha256 != second.sha256
    assert len(first.sha256) == 64


def test_schema_problems_are_located_at_their_lines() -> None:
    text = VALID.replace("c: 0.05}", "c: -1}").replace("p: 0.2}", "p: 0.2, colour: red}")
    text += "final_survey: {title: End, items: [{id: age, kind: number, text: Age, min: 90, max: 18}]}\n"
    found = problems_of(text)
    assert (4, "conditions[0].c", "Input should be greater than or equal to 0") in found
    assert (5, "conditions[1].colour", "unknown key (not part of the protocol schema)") in found
    assert any(
        line == 12 and location == "final_survey.items[0]" and "below max" in msg for line, location, msg in found
    )
    assert len(found) == 3


def test_repeat_rule_allow_is_refused_for_people() -> None:
    found = problems_of(VALID.replace("c: 0.05}", "c: 0.05, repeat_rule: allow}"))
    assert [(line, location) for line, location, _ in found] == [(4, "conditions[0].repeat_rule")]
    assert "same question twice" in found[0][2]


def test_cross_field_problems_are_all_reported_with_their_locations() -> None:
    text = VALID.replace("id: rand", "id: ours").replace("seeds: [1, 2]", "seeds: [1]")
    found = problems_of(text)
    assert (5, "conditions[1].id", "condition id 'ours' is used twice") in found
    assert (6, "episodes.seeds", "1 seeds for 2 episodes per condition") in found


def test_missing_field_points_at_its_parent() -> None:
    found = problems_of(VALID.replace("consent: {text: Please agree.}\n", ""))
    assert found == [(1, "consent", "Field required")]


def test_duplicate_keys_are_problems_not_silently_collapsed() -> None:
    found = problems_of(VALID + "title: Again\n")
    assert found == [(12, "title", "duplicate key 'title'")]


def test_yaml_syntax_error_has_a_line() -> None:
    found = problems_of(VALID + "block_label: [unclosed\n")
    assert len(found) == 1
    assert found[0][0] == 13
    assert found[0][2].startswith("YAML syntax")


def test_a_protocol_is_a_mapping() -> None:
    assert problems_of("- just a list\n") == [(1, "", "a protocol is a YAML mapping (key: value lines)")]


def test_scenario_order_is_fixed_unless_the_protocol_says_otherwise() -> None:
    protocol = parse_protocol(VALID).protocol
    assert protocol.episodes.order == "fixed"
    assert protocol.scenario_design_rows() == 1
    assert [protocol.scenario_order_for(c, key) for c in range(2) for key in (0, 5)] == [(0, 1)] * 4


def test_scenario_orders_of_a_protocol_are_those_of_the_ordering_function() -> None:
    latin = parse_protocol(VALID.replace("seeds: [1, 2]}", "seeds: [1, 2], order: latin_square}")).protocol
    assert latin.scenario_design_rows() == len(williams_square(2)) == 2
    assert [latin.scenario_order_for(0, key) for key in range(3)] == [(0, 1), (1, 0), (0, 1)]
    assert latin.scenario_order_for(1, 0) == scenario_order(2, "latin_square", 0, 1) == (1, 0)
    text = VALID.replace("seeds: [1, 2]}", "seeds: [1, 2], order: shuffled, order_seed: 3}")
    shuffled = parse_protocol(text).protocol
    for key in range(5):
        expected = scenario_order(2, "shuffled", key, 1, shuffle_generator(3, key, 1))
        assert shuffled.scenario_order_for(1, key) == expected


def test_scenario_order_problems_are_located() -> None:
    found = problems_of(VALID.replace("seeds: [1, 2]}", "seeds: [1, 2], order: backwards}"))
    assert [(line, location) for line, location, _ in found] == [(6, "episodes.order")]
    found = problems_of(VALID.replace("seeds: [1, 2]}", "seeds: [1, 2], order_seed: 4}"))
    assert found == [(6, "episodes.order_seed", "order_seed seeds a shuffled order; this order is fixed")]


def test_the_safety_filter_is_off_unless_the_protocol_sets_it_within_range() -> None:
    assert parse_protocol(VALID).protocol.episodes.safety_filter_steps == 0
    on = parse_protocol(VALID.replace("seeds: [1, 2]}", "seeds: [1, 2], safety_filter_steps: 2}")).protocol
    assert on.episodes.safety_filter_steps == 2
    for bad in ("-1", "6", "two"):
        found = problems_of(VALID.replace("seeds: [1, 2]}", f"seeds: [1, 2], safety_filter_steps: {bad}}}"))
        assert [(line, location) for line, location, _ in found] == [(6, "episodes.safety_filter_steps")]


def test_block_labels_are_opaque_letters() -> None:
    protocol = parse_protocol(VALID).protocol
    assert [protocol.label_for_block(i) for i in range(3)] == ["Car A", "Car B", "Car C"]
    found = problems_of(VALID + "block_label: 'Car {method}'\n")
    assert [location for _, location, _ in found] == ["block_label"]


def test_cli_validate_reports_problems_and_exit_status(tmp_path: Path) -> None:
    runner = CliRunner()
    good = runner.invoke(app, ["protocol", "validate", str(PROTOCOLS / "demo.yaml")])
    assert good.exit_code == 0, good.output
    assert "ok: study 'demo'" in good.output
    bad_file = tmp_path / "bad.yaml"
    bad_file.write_text(VALID.replace("c: 0.05}", "c: -1}"), encoding="utf-8")
    bad = runner.invoke(app, ["protocol", "validate", str(bad_file)])
    assert bad.exit_code == 1
    assert f"{bad_file}:4:" in bad.output
    assert "conditions[0].c" in bad.output


def test_cli_schema_prints_the_committed_schema() -> None:
    result = CliRunner().invoke(app, ["protocol", "schema"])
    assert result.exit_code == 0
    assert result.output == protocol_json_schema_text()
