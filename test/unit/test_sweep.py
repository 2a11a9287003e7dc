"""Sweeps: the matrix, resuming, the statistics, the tuning objective and the command line."""

from __future__ import annotations

import json
import math

import pytest

from race_control.sweep import (
    format_table,
    load_results,
    Matrix,
    median_interval,
    RaceSpec,
    run_sweep,
    summarise,
    wilson_interval,
)
from race_control.sweep_cli import main as sweep_main
from race_control.sweep_cli import parse_seeds
from race_control.tune import objective


def _row(spec: RaceSpec, passed: int = 3, lap: float | None = 20.0, result: str = "finished"):
    return {
        "key": spec.key(),
        **spec.as_dict(),
        "result": result,
        "gates_total": 3,
        "gates_passed": passed,
        "collisions": 0,
        "lap_time_s": lap,
        "sim_s": 25.0,
    }


def test_matrix_is_the_product_in_seed_major_order_with_parameter_axes() -> None:
    m = Matrix(
        strategies=("a", "b"),
        tracks=("t",),
        lightings=("daylight", "artificial"),
        seeds=(1, 2),
        parameter_axes={"a.k": [1, 2]},
    )
    races = m.races()
    assert len(races) == 2 * 2 * 2 * 2
    assert [r.seed for r in races[:8]] == [1] * 8  # a cut-short sweep covers every axis
    assert {dict(r.overrides)["a.k"] for r in races} == {1, 2}
    assert len({r.key() for r in races}) == len(races)


def test_race_key_is_stable_and_depends_on_every_field() -> None:
    a = RaceSpec("gate_frame", "three_gates.yaml", seed=3, overrides=(("x", 1.0),))
    assert (
        a.key()
        == RaceSpec("gate_frame", "three_gates.yaml", seed=3, overrides=(("x", 1.0),)).key()
    )
    assert (
        a.key()
        != RaceSpec("gate_frame", "three_gates.yaml", seed=4, overrides=(("x", 1.0),)).key()
    )
    assert (
        a.key()
        != RaceSpec("gate_frame", "three_gates.yaml", seed=3, overrides=(("x", 2.0),)).key()
    )


def test_a_finished_race_is_not_run_again_and_an_error_or_torn_line_is(tmp_path) -> None:
    m = Matrix(strategies=("s",), tracks=("t",), seeds=(1, 2, 3))
    specs = m.races()
    with (tmp_path / "races.jsonl").open("w") as f:
        f.write(json.dumps(_row(specs[0])) + "\n")
        f.write(json.dumps({**_row(specs[1]), "result": "error"}) + "\n")
        f.write('{"key": "torn')  # killed while writing
    assert set(load_results(tmp_path / "races.jsonl")) == {specs[0].key()}
    ran: list[RaceSpec] = []

    def fake(todo):
        for spec in todo:
            ran.append(spec)
            yield _row(spec)

    run = run_sweep(m, tmp_path, executor=fake, progress=False)
    assert [s.seed for s in ran] == [2, 3]
    assert run.ran == 2 and run.skipped == 1 and len(run.rows) == 3
    again = run_sweep(m, tmp_path, executor=fake, progress=False)
    assert again.ran == 0 and len(again.rows) == 3


def test_wilson_interval_matches_the_textbook_values() -> None:
    lo, hi = wilson_interval(9, 10)
    assert lo == pytest.approx(0.5958, abs=1e-3) and hi == pytest.approx(0.9821, abs=1e-3)
    assert wilson_interval(0, 0) == (0.0, 1.0)
    lo, hi = wilson_interval(10, 10)
    assert hi == 1.0 and lo == pytest.approx(0.7225, abs=1e-3)


def test_median_interval_covers_the_median_and_needs_six_values() -> None:
    assert median_interval([1, 2, 3, 4, 5]) is None
    lo, hi = median_interval(list(range(1, 21)))
    assert lo == 6 and hi == 15  # the binomial order statistics for n = 20
    assert lo <= 10.5 <= hi


def test_summary_counts_gates_collisions_crashes_and_laps() -> None:
    specs = Matrix(strategies=("s",), tracks=("t",), seeds=tuple(range(1, 7))).races()
    rows = [
        _row(
            sp,
            passed=3 if i else 2,
            lap=20.0 + i if i else None,
            result="finished" if i else "crashed",
        )
        for i, sp in enumerate(specs)
    ]
    rows[1]["collisions"] = 2
    (g,) = summarise(rows, by=("strategy",))
    assert g["races"] == 6 and g["finished"] == 5 and g["crashes"] == 1
    assert g["gates_passed_pct"] == pytest.approx(100 * 17 / 18, abs=0.1)
    assert g["collisions_per_race"] == pytest.approx(2 / 6, abs=1e-3)
    assert g["lap_median_s"] == 23.0
    assert g["crossing_split_cm"] is None      # no race kept an estimate


def test_summary_splits_the_crossings_into_tracking_and_estimate() -> None:
    specs = Matrix(strategies=("racing_line",), tracks=("t",), seeds=(1, 2)).races()
    rows = [_row(sp, passed=3, lap=10.0, result="finished") for sp in specs]
    # race 1: 3 cm right, the estimate said 1 cm right (2 cm of estimate error); race 2:
    # 4 cm left, the estimate 4 cm left (all tracking); a paper strategy's row: no estimate
    rows[0]["crossings"] = [{"gate": 0, "event": "passed", "offset_m": [0.03, 0.0],
                             "estimated_offset_m": [0.01, 0.0]}]
    rows[1]["crossings"] = [{"gate": 0, "event": "collision", "offset_m": [-0.04, 0.0],
                             "estimated_offset_m": [-0.04, 0.0]},
                            {"gate": 1, "event": "passed", "offset_m": [0.5, 0.0],
                             "estimated_offset_m": None}]
    (g,) = summarise(rows, by=("strategy",))
    split = g["crossing_split_cm"]
    assert split["crossings"] == 2
    assert split["true"] == pytest.approx(100 * math.sqrt((0.03 ** 2 + 0.04 ** 2) / 2), abs=0.01)
    assert split["tracking"] == pytest.approx(100 * math.sqrt((0.01 ** 2 + 0.04 ** 2) / 2),
                                              abs=0.01)
    assert split["estimate"] == pytest.approx(100 * math.sqrt(0.02 ** 2 / 2), abs=0.01)
    assert "3.5/2.9/1.4" in format_table([g], ("strategy",))


def test_objective_puts_any_missed_gate_before_any_lap_time() -> None:
    fast_miss = [{"gates_total": 3, "gates_passed": 2, "lap_time_s": None}]
    slow_all = [{"gates_total": 3, "gates_passed": 3, "lap_time_s": 89.0}]
    assert objective(slow_all, 90.0) < objective(fast_miss, 90.0)
    assert objective(
        [{"gates_total": 3, "gates_passed": 3, "lap_time_s": 10.0}], 90.0
    ) < objective(slow_all, 90.0)


def test_seed_ranges_parse() -> None:
    assert parse_seeds("1-3,8") == [1, 2, 3, 8]
    with pytest.raises(Exception):
        parse_seeds("3-1")


def test_unknown_or_bad_parameter_is_exit_2_before_any_race(tmp_path, capsys) -> None:
    assert (
        sweep_main(
            ["sweep", "--set", "gate_frame.bogus=1", "--out", str(tmp_path), "--realism", "ideal"]
        )
        == 2
    )
    assert "gate_frame.bogus" in capsys.readouterr().err
    assert (
        sweep_main(
            ["sweep", "--set", "gate_frame.d1_m=-1", "--out", str(tmp_path), "--realism", "ideal"]
        )
        == 2
    )
    assert "d1_m" in capsys.readouterr().err
    assert not (tmp_path / "races.jsonl").exists()


def test_realism_settings_are_part_of_the_key_and_the_plain_keys_stay() -> None:
    # the key of a race without settings is the one sweeps wrote before settings existed, so
    # resuming an older sweep runs nothing again (key taken from such a races.jsonl)
    old = RaceSpec("racing_line", "three_gates.yaml", realism="real", seed=1)
    assert old.key() == "00e5394fc0e72d46"
    plain = RaceSpec("gate_frame", "three_gates.yaml", realism="real", seed=3)
    assert "realism_set" not in plain.as_dict()
    off = RaceSpec(
        "gate_frame", "three_gates.yaml", realism="real", seed=3,
        realism_set=(("camera_pitch_deg_range", (0.0, 0.0)),),
    )
    assert off.key() != plain.key()
    assert off.as_dict()["realism_set"] == {"camera_pitch_deg_range": (0.0, 0.0)}
    m = Matrix(("gate_frame",), ("t",), realisms=("real",), realism_set={"dead_time_s": 0.0})
    assert all(dict(r.realism_set) == {"dead_time_s": 0.0} for r in m.races())


def test_a_realism_setting_reaches_the_race(tmp_path) -> None:
    # the unknown camera pitch switched off: the race reports what it drew, 0 deg
    assert (
        sweep_main(
            [
                "sweep", "--strategy", "gate_frame", "--track", "three_gates", "--lighting",
                "daylight", "--realism", "real", "--seeds", "1", "--timeout", "0.5",
                "--realism-set", "camera_pitch_deg_range=[0, 0]", "--jobs", "1", "--quiet",
                "--out", str(tmp_path),
            ]
        )
        == 0
    )
    (row,) = load_results(tmp_path / "races.jsonl").values()
    assert row["realism_set"] == {"camera_pitch_deg_range": [0, 0]}
    assert row["realism_drawn"]["camera_pitch_deg"] == 0.0
    assert row["track"] == "three_gates"  # a bare track name resolves under params/tracks
    assert (row["result"], row["reason"]) == ("timeout", "timeout")  # 0.5 s: no gate yet


def test_an_unknown_or_bad_realism_setting_is_exit_2(tmp_path, capsys) -> None:
    for setting, named in (("no_such_effect=1", "no_such_effect"), ("dead_time_s=abc", "dead")):
        assert (
            sweep_main(["sweep", "--realism-set", setting, "--out", str(tmp_path), "--quiet"])
            == 2
        )
        assert named in capsys.readouterr().err
    assert not (tmp_path / "races.jsonl").exists()


def test_every_strategy_has_a_tuning_space_around_what_we_fly() -> None:
    from race_control.overrides import check_override
    from race_control.strategies import default_parameters, parameters_from_yaml, STRATEGIES
    from race_control.tune import DEFAULT_SPACES
    from tello_common.paths import params_dir

    flown = {**default_parameters(), **parameters_from_yaml(params_dir() / "race_controller.yaml")}
    assert set(DEFAULT_SPACES) == set(STRATEGIES)
    for strategy, space in DEFAULT_SPACES.items():
        for key, (lo, hi) in space.items():
            assert key.startswith(strategy + ".")
            assert check_override("race_controller", key, lo) is None
            assert check_override("race_controller", key, hi) is None
            # the study starts from the flown values: they must lie inside the space
            assert lo <= flown[key] <= hi, (key, flown[key])


def test_detector_settings_reach_the_spec_and_bad_ones_are_exit_2(tmp_path, capsys) -> None:
    plain = RaceSpec("racing_line", "three_gates.yaml", realism="real", seed=1)
    cue = RaceSpec(
        "racing_line", "three_gates.yaml", realism="real", seed=1,
        detector_set=(("frame_cue", False),),
    )
    assert plain.key() == "00e5394fc0e72d46" and cue.key() != plain.key()
    assert cue.as_dict()["detector_set"] == {"frame_cue": False}
    for setting, named in (("no_such=1", "no_such"), ("frame_cue=3", "frame_cue"),
                           ("rescan_period=0", "rescan_period")):
        assert (
            sweep_main(["sweep", "--detector-set", setting, "--out", str(tmp_path), "--quiet"])
            == 2
        )
        assert named in capsys.readouterr().err
    assert not (tmp_path / "races.jsonl").exists()


def test_a_frame_clock_is_part_of_the_key_and_a_bad_one_is_exit_2(tmp_path, capsys) -> None:
    plain = RaceSpec("racing_line", "three_gates.yaml", realism="real", seed=1)
    clocked = RaceSpec("racing_line", "three_gates.yaml", realism="real", seed=1,
                       frame_clock_min_latency_s=0.15)
    assert plain.key() == "00e5394fc0e72d46" and clocked.key() != plain.key()
    assert "frame_clock_min_latency_s" not in plain.as_dict()
    assert clocked.as_dict()["frame_clock_min_latency_s"] == 0.15
    m = Matrix(("racing_line",), ("t",), realisms=("real",), frame_clock_min_latency_s=0.2)
    assert all(r.frame_clock_min_latency_s == 0.2 for r in m.races())
    for argv, named in ((["--strategy", "racing_line", "--frame-clock", "-0.1"], "[0, 5)"),
                        (["--strategy", "gate_frame", "--frame-clock", "0.15"], "racing_line")):
        assert sweep_main(["sweep", *argv, "--out", str(tmp_path), "--quiet"]) == 2
        assert named in capsys.readouterr().err
    assert not (tmp_path / "races.jsonl").exists()


def test_the_parameter_files_are_read_once_and_a_resume_with_other_files_is_refused(
    tmp_path, monkeypatch, capsys
) -> None:
    """An edit while a sweep runs reaches none of its races; resuming after it is refused.

    A sweep once wrote "unknown parameter" rows for every race after a params file changed
    under it: each race read the files anew.
    """
    import shutil

    from race_control.sweep import ParamsMismatchError, run_race
    from tello_common.paths import params_dir

    mine = tmp_path / "params"
    shutil.copytree(params_dir(), mine)
    monkeypatch.setenv("TELLO_RACING_PARAMS", str(mine))
    controller = mine / "race_controller.yaml"
    flown = controller.read_text()
    assert "racing_line.max_speed_mps: 0.8\n" in flown
    m = Matrix(strategies=("racing_line",), tracks=("three_gates.yaml",), seeds=(1, 2),
               timeout_s=1.0)

    def edit_then_fly(todo):
        controller.write_text(flown.replace("max_speed_mps: 0.8\n", "max_speed_mps: -1.0\n"))
        for spec in todo:
            yield run_race(spec)

    out = tmp_path / "sweep"
    out.mkdir()
    run = run_sweep(m, out, executor=edit_then_fly, progress=False)
    assert [r["result"] for r in run.rows] == ["timeout", "timeout"]  # flown, with the old file
    assert {r["params_sha"] for r in run.rows} == {run.params_sha}
    # a race given no snapshot reads the file as it is now: the check above can fail
    bare = run_race(m.races()[0])
    assert bare["result"] == "error" and "max_speed_mps" in bare["reason"]
    controller.write_text(flown.replace("max_speed_mps: 0.8\n", "max_speed_mps: 0.7\n"))
    with pytest.raises(ParamsMismatchError, match=run.params_sha):
        run_sweep(m, out, executor=edit_then_fly, progress=False)
    argv = ["sweep", "--strategy", "racing_line", "--track", "three_gates.yaml", "--lighting",
            "daylight", "--realism", "ideal", "--seeds", "1-2", "--timeout", "1.0", "--quiet",
            "--out", str(out)]
    assert sweep_main(argv) == 2  # the command line says why, before any race
    assert "other parameter files" in capsys.readouterr().err
    controller.write_text(flown)  # the files the rows were flown with: resumed, nothing to run
    again = run_sweep(m, out, executor=edit_then_fly, progress=False)
    assert again.ran == 0 and again.params_sha == run.params_sha


def test_a_race_row_says_where_each_gate_was_crossed(tmp_path) -> None:
    # racing_line in the kind world passes gate 0 about 6 s after the start
    assert sweep_main(
        ["sweep", "--strategy", "racing_line", "--track", "three_gates", "--lighting",
         "daylight", "--realism", "ideal", "--seeds", "1", "--timeout", "8", "--jobs", "1",
         "--quiet", "--out", str(tmp_path)]
    ) == 0
    (row,) = load_results(tmp_path / "races.jsonl").values()
    passed = [c for c in row["crossings"] if c["event"] == "passed"]
    assert row["gates_passed"] >= 1 and len(passed) == row["gates_passed"]
    assert [c["gate"] for c in passed] == list(range(row["gates_passed"]))
    right, up = passed[0]["offset_m"]
    assert abs(right) < 0.11 and abs(up) < 0.11      # inside the opening, clear of the bars
    # and where the estimate put it then: near the truth (the kind world's estimate is good to
    # a few cm), so the row splits the offset into the tracking's part and the estimate's
    seen_right, seen_up = passed[0]["estimated_offset_m"]
    assert abs(seen_right - right) < 0.06 and abs(seen_up - up) < 0.06
    assert (seen_right, seen_up) != (right, up)      # the estimate's own, not the truth again
