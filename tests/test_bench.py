"""drake-gait bench on a tiny budget: every number it promises is there (none is asserted: the
speed depends on the machine)."""

import json

import numpy as np

from drake_gait import bench

MICRO = {"planner_tick", "lp_solve", "analyzer_tick", "manipulation_tick", "qp_solve"}
CLOSED_LOOP = {"controller_tick_ms", "sensing_tick_ms", "realtime_factor",
               "plant_only_realtime_factor", "ratio", "closed_loop_wall_s", "plant_only_wall_s",
               "held", "gait_count", "time_step_s", "control_period_s",
               "reference_plant_realtime_factor", "target_scale", "targets"}


def test_micro_benchmarks_time_every_piece():
    results = bench.micro_benchmarks(n=3)
    assert set(results) == MICRO
    for r in results.values():
        assert r["n"] == 3 and 0 < r["median"] <= r["p99"] <= r["max"]


def test_main_prints_json_of_both_parts(capsys):
    assert bench.main(["--json", "--duration", "0.02", "--samples", "2"]) == 0
    results = json.loads(capsys.readouterr().out)
    assert set(results["micro"]) == MICRO
    closed = results["closed_loop"]
    assert CLOSED_LOOP <= closed.keys()
    assert closed["duration_s"] == 0.02 and closed["held"] is True
    assert closed["controller_tick_ms"]["ticks"] >= round(0.02 / closed["control_period_s"])
    assert closed["sensing_tick_ms"]["ticks"] == closed["controller_tick_ms"]["ticks"]
    assert closed["time_step_s"] > 0 and closed["control_period_s"] > 0
    assert np.isclose(closed["ratio"],
                      closed["realtime_factor"] / closed["plant_only_realtime_factor"])
    # The targets scale with the machine, gauged by the plant alone on the reference scene.
    scale = bench.REFERENCE_PLANT_FACTOR / closed["reference_plant_realtime_factor"]
    assert np.isclose(closed["target_scale"], scale)
    assert closed["targets"] == {**{k: scale * v for k, v in bench.TARGETS.items()},
                                 "ratio": bench.RATIO_TARGET}


def test_the_reference_scene_is_the_targets_step_and_mesh_on_a_copy():
    scenario = bench.load_scenario(bench.CYLINDER)
    reference = bench.reference_scene(scenario)
    assert reference.plant.time_step == 0.001 and reference.hand.fingertip_resolution == 0.01
    assert scenario.plant.time_step == 0.002 and scenario.hand.fingertip_resolution == 0.005
    assert reference.object == scenario.object and reference.controller == scenario.controller


def test_main_prints_a_table(capsys):
    assert bench.main(["--duration", "0.01", "--samples", "1"]) == 0
    out = capsys.readouterr().out
    assert "controller tick" in out and "real-time factor" in out and "qp_solve" in out
    assert "targets here" in out
