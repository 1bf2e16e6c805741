"""`drake-gait eval`: verdicts and the table, on made-up metrics (the runs are too long here)."""

import math

from drake_gait import SCENARIOS_DIR, evaluate
from drake_gait.cli import main
from drake_gait.evaluate import ACCEPTANCE, ON_REQUEST, PAPER, TARGETS, format_table
from drake_gait.scenario import builtin_names

GOOD = {"dropped": False, "rotation_rad": 4.2 * math.pi, "max_position_error_m": 0.004,
        "max_orientation_error_rad": 0.015, "gait_count": 12, "gait_quality_rate_positive": 0.97,
        "realtime_factor": 2.1, "max_yaw_rad": 13.5, "goals_reached": 20}


def _verdicts(targets, metrics):
    return {t.name: t.passed(metrics) for t in targets}


def test_paper_targets_pass_and_fail_on_their_numbers():
    assert all(_verdicts(PAPER, GOOD).values())
    for key, bad in (("rotation_rad", 3.0 * math.pi), ("max_position_error_m", 0.006),
                     ("max_orientation_error_rad", 0.03), ("gait_count", 7),
                     ("gait_quality_rate_positive", 0.9), ("dropped", True)):
        verdicts = _verdicts(PAPER, {**GOOD, key: bad})
        assert sum(not ok for ok in verdicts.values()) == 1, key
    assert not all(_verdicts(PAPER, {**GOOD, "gait_quality_rate_positive": None}).values())


def test_no_gaits_contrast_is_a_stall_below_a_quarter_turn():
    targets = ACCEPTANCE["cylinder_no_gaits"]
    assert all(_verdicts(targets, {**GOOD, "max_yaw_rad": 1.4}).values())
    assert not all(_verdicts(targets, {**GOOD, "max_yaw_rad": 1.7}).values())


def test_every_row_bounds_the_position_error_after_the_lift_by_10_mm():
    for name, targets in ACCEPTANCE.items():
        verdicts = _verdicts(targets, {**GOOD, "max_position_error_m": 0.011})
        failed = [target for target, ok in verdicts.items() if not ok]
        assert any(t.startswith("max_position_error_m <=") for t in failed), name
    general = ACCEPTANCE["sphere"]
    assert all(_verdicts(general, {**GOOD, "max_position_error_m": 0.0099}).values())
    assert not all(_verdicts(general, {**GOOD, "max_position_error_m": None}).values())


def test_table_names_each_failed_target():
    rows = [{"scenario": "cylinder", "metrics": GOOD,
             "checks": _verdicts(PAPER, GOOD)},
            {"scenario": "ellipsoid", "metrics": {**GOOD, "gait_count": 3},
             "checks": _verdicts(PAPER, {**GOOD, "gait_count": 3})},
            {"scenario": "sphere", "metrics": {"error": "boom"}, "checks": {"ran": False}}]
    table = format_table(rows).splitlines()
    assert "PASS" in table[2] and "FAIL: gait_count >= 8" in table[3]
    assert "did not run: boom" in table[4]


def test_unknown_acceptance_scenario_is_bad_input(tmp_path, capsys):
    assert main(["eval", "nope", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "'nope'" in err and "cylinder, ellipsoid," in err


def test_eval_runs_built_in_scenarios_named_by_name_or_file_name(tmp_path, monkeypatch):
    assert set(TARGETS) <= set(builtin_names(SCENARIOS_DIR))
    ran = []
    monkeypatch.setattr(evaluate, "evaluate", lambda out, names, *_: ran.append(names) or [])
    assert main(["eval", "cylinder", "sphere.yaml", "--out", str(tmp_path)]) == 0
    assert ran == [["cylinder", "sphere"]]
    # The paper's controller as written runs when named, not by default.
    assert main(["eval", "cylinder_paper", "--out", str(tmp_path)]) == 0
    assert main(["eval", "--out", str(tmp_path)]) == 0
    assert ran[1:] == [["cylinder_paper"], list(ACCEPTANCE)]
    assert "cylinder_paper" not in ACCEPTANCE and ON_REQUEST["cylinder_paper"] == PAPER
