"""Scenario loading: built-ins, user files, and bad input named before anything runs."""

from pathlib import Path

import pytest
import yaml
from tests.model_dumps import differing_paths

from vfal.scenario import ScenarioError, builtin_names, load_scenario, scenario_from_dict

REQUIRED_BUILTINS = {"fixed", "1d", "1d_fast", "3d", "2d_human"}


def test_builtins_load_and_match_the_paper() -> None:
    assert REQUIRED_BUILTINS <= set(builtin_names())
    kinds = {n: load_scenario(n) for n in REQUIRED_BUILTINS}
    assert kinds["fixed"].base.kind == "fixed"
    assert kinds["1d"].base.kind == "cable_1d" and kinds["1d"].nut.kind == "cylinder"
    assert kinds["3d"].base.kind == "motor_3d" and kinds["3d"].nut.kind == "cross_fin"
    # Paper Experiment 4: double speed.
    assert kinds["1d_fast"].base.cable.speed_mm_s == 2 * kinds["1d"].base.cable.speed_mm_s
    # Paper: eight fins on the cylinder nut; the cross-fin nut's fins are smaller.
    assert kinds["1d"].nut.fins == 8
    assert kinds["3d"].nut.fin_radius_mm < kinds["1d"].nut.fin_radius_mm


def test_user_file_works(tmp_path: Path) -> None:
    f = tmp_path / "mine.yaml"
    f.write_text(
        yaml.safe_dump(
            {"name": "mine", "base": {"kind": "cable_1d", "cable": {"speed_mm_s": 12.5}}}
        )
    )
    s = load_scenario(f)
    assert s.name == "mine" and s.base.cable.speed_mm_s == 12.5


@pytest.mark.parametrize(
    ("data", "field", "value", "allowed"),
    [
        ({"name": "x", "base": {"kind": "boat"}}, "base.kind", "'boat'", "allowed values"),
        ({"name": "x", "nut": {"kind": "bolt"}}, "nut.kind", "'bolt'", "allowed values"),
        (
            {"name": "x", "base": {"cable": {"speed_mm_s": -3}}},
            "base.cable.speed_mm_s",
            "-3",
            "greater than or equal to 0",
        ),
        (
            {"name": "x", "sensor": {"force_noise_n": float("nan")}},
            "sensor.force_noise_n",
            "nan",
            "finite",
        ),
        ({"base": {}}, "name", "(missing)", "required"),
        (
            {"name": "x", "nut": {"fin_peak_force_n": {"low": 9, "high": 3}}},
            "nut.fin_peak_force_n",
            "'low': 9",
            "must not exceed",
        ),
        ({"name": "x", "camera": {"widht_px": 3}}, "camera.widht_px", "3", "unknown field"),
        (
            {"name": "x", "controller": {"limit_stage": "smooth"}},
            "controller.limit_stage",
            "smooth",
            "'replan' or 'saturate'",
        ),
        (
            {"name": "x", "vision": {"latency_jitter_s": -0.01}},
            "vision.latency_jitter_s",
            "-0.01",
            "greater than or equal to 0",
        ),
        (
            {"name": "x", "vision": {"depth_scale_error_fraction": 0.5}},
            "vision.depth_scale_error_fraction",
            "0.5",
            "less than or equal to 0.2",
        ),
        (
            {"name": "x", "vision": {"dropout_burst_frames": 0.5}},
            "vision.dropout_burst_frames",
            "0.5",
            "greater than or equal to 1",
        ),
        (
            {"name": "x", "vision": {"dropout_burst_frames": 2, "dropout_probability": 0.8}},
            "dropout_burst_frames = 2",
            "dropout_probability f = 0.8",
            "must be >= 4 frames",
        ),
        (
            {"name": "x", "vision": {"latency_jitter_s": 0.01, "latency_s": 0.0}},
            "latency_jitter_s = 0.01",
            "latency_s = 0.0",
            "needs latency_s > 0",
        ),
    ],
)
def test_bad_input_names_field_value_and_allowed(
    data: dict, field: str, value: str, allowed: str
) -> None:
    with pytest.raises(ScenarioError) as err:
        scenario_from_dict(data, "test")
    msg = str(err.value)
    assert field in msg and value in msg and allowed.lower() in msg.lower(), msg


def test_cross_field_consistency() -> None:
    with pytest.raises(ScenarioError, match=r"needs response_time_s >= 0\.15 s"):
        scenario_from_dict(
            {"name": "x", "controller": {"limit_stage": "saturate", "response_time_s": 0.1}}
        )
    # The schema's bound is the simulator's (written twice: the schema loads without it).
    from vfal.sim.position_controller import SATURATE_MIN_RESPONSE_S

    assert SATURATE_MIN_RESPONSE_S == 0.15
    with pytest.raises(ScenarioError, match="whole multiple"):
        scenario_from_dict({"name": "x", "physics": {"timestep_s": 0.0015}})
    with pytest.raises(ScenarioError, match="fin_radius_mm"):
        scenario_from_dict({"name": "x", "nut": {"fin_radius_mm": 3.0}})


def test_unknown_name_and_bad_yaml(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="unknown scenario 'nope'"):
        load_scenario("nope")
    f = tmp_path / "bad.yaml"
    f.write_text("name: [unclosed")
    with pytest.raises(ScenarioError, match="not valid YAML"):
        load_scenario(f)


def test_older_depth_noise_field_still_loads() -> None:
    # Before the stereo model, camera.depth_noise_m was the std at 0.5 m, growing with range
    # squared; the formula z^2 * subpixel / (f * B) gives the same std at 0.5 m.
    s = scenario_from_dict({"name": "old", "camera": {"depth_noise_m": 0.0005}})
    cam = s.camera
    assert cam.depth_subpixel_rms_px == pytest.approx(0.0005 * 447.0 * 0.05 / 0.25)
    at_half_m = 0.5**2 * cam.depth_subpixel_rms_px / (cam.depth_focal_native_px * 0.05)
    assert at_half_m == pytest.approx(0.0005)
    with pytest.raises(ScenarioError, match="not both"):
        scenario_from_dict(
            {"name": "x", "camera": {"depth_noise_m": 0.001, "depth_subpixel_rms_px": 0.1}}
        )


def test_the_schemas_burst_rule_is_the_processs() -> None:
    # Written twice (the schema loads without perception): the same verdict on a grid that
    # straddles both bounds (L >= 1 and L >= f / (1 - f)).
    from vfal.perception.vision_errors import check_burst_parameters

    for f in (0.0, 0.1, 0.5, 0.8, 0.95, 1.0):
        for burst in (1.0, 1.5, 4.0, 19.0, 20.0):
            try:
                check_burst_parameters(f, burst)
                ok = True
            except ValueError:
                ok = False
            data = {"dropout_probability": f, "dropout_burst_frames": burst}
            try:
                scenario_from_dict({"name": "x", "vision": data})
                schema_ok = True
            except ScenarioError:
                schema_ok = False
            assert ok == schema_ok, (f, burst)


def test_the_clean_vision_example_is_2d_human_agile_with_only_its_vision_changed() -> None:
    # The bound docs/control.md draws from it holds only if the hand, base, nut and arm are
    # the built-in's: every field but the name, the description, the camera's rate and the
    # vision's noise and dropouts must equal 2d_human_agile's.
    path = Path(__file__).parents[2] / "examples" / "scenarios" / "2d_human_agile_clean_vision.yaml"
    clean = load_scenario(path).model_dump(mode="json")
    agile = load_scenario("2d_human_agile").model_dump(mode="json")
    assert differing_paths(clean, agile) == {
        "name",
        "description",
        "camera.rate_hz",
        "vision.position_noise_mm",
        "vision.rotation_noise_deg",
        "vision.dropout_probability",
    }
    assert clean["vision"]["latency_s"] == agile["vision"]["latency_s"] == 0.08
    assert clean["camera"]["rate_hz"] == 120.0 and clean["vision"]["position_noise_mm"] == 0.0
