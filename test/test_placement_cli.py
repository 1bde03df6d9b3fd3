"""reathm-placement end to end on a coarse J-2 problem: the JSON result and the PNGs, and bad
input as one clear line with a non-zero exit status (never a traceback)."""
import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from conftest import write_parameter_file
from reathm_allocation.placement.cli import main

J2 = Path(__file__).resolve().parents[1] / "config/placement/j2_barge.yaml"


def coarse_spec(path: Path, changes: dict | None = None, plots: bool = False) -> Path:
    tree = yaml.safe_load(J2.read_text())["/**"]["ros__parameters"]
    problem = tree["placement_problem"]
    problem["workspace"]["grid"] = {"spacing": 0.5, "yaw_spacing_deg": 10.0, "boundary_points": 16}
    problem["search"].update({"parameter_step": 0.75, "refine_step": 0.25})
    problem["plots"].update({"enabled": plots, "map_spacing": 0.5, "map_yaw_step_deg": 5.0})
    for dotted, value in (changes or {}).items():
        node = problem
        *parents, leaf = dotted.split(".")
        for parent in parents:
            node = node[parent]
        node[leaf] = value
    return write_parameter_file(path, tree)


def test_cli_writes_the_result_and_the_plots(tmp_path, capsys):
    spec = coarse_spec(tmp_path / "spec.yaml", plots=True)
    out = tmp_path / "out" / "result.json"
    assert main([str(spec), "--out", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["grid"]["cells_K"] > 0 and result["timing"]["total_s"] > 0.0
    names = [item["name"] for item in result["prioritisations"]]
    assert names == ["prioritisation_1", "prioritisation_2", "prioritisation_3"]
    for item in result["prioritisations"]:
        assert item["optimum"]["class"] == "crossed" and item["runner_up"]["class"] == "uncrossed"
        assert item["optimum"]["value"] < item["runner_up"]["value"]
        assert item["optimum"]["admissible"] and item["optimum"]["min_feasibility_margin_N"] > 0.0
    curve = result["cost_curve"]
    assert (len(curve["l_pa"]) == len(curve["admissible"])
            == len(curve["global_measure"]["prioritisation_1"]))
    assert any(curve["admissible"]) and not all(curve["admissible"])
    example = {item["name"]: item for item in result["example_1"]}
    assert example["platform_configuration_1"]["wrench_feasible"]
    assert not example["platform_configuration_2"]["wrench_feasible"]
    assert example["platform_configuration_2"]["failing_vertices"] == ["(+,-,-)", "(+,+,-)"]
    assert example["platform_configuration_2"]["box_at_origin"]["failing_vertices"] == [
        "(+,-,-)", "(+,-,+)", "(+,+,-)"]
    assert [item["admissible"] for item in result["reference_configurations"]] == [True, True]
    for suffix in ("wrench_feasible_workspace", "cost_maps", "cost_curve", "geometry"):
        png = tmp_path / "out" / f"result_{suffix}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "platform_configuration_2: NOT wrench feasible" in capsys.readouterr().err


@pytest.mark.parametrize("changes, message", [
    ({"prioritisation_1.kappa_3": [0.2, -0.2, 0.02]},
     "placement_problem.prioritisation_1.kappa_3"),
    ({"workspace.bound": -3.0}, "N_req would be empty"),
    ({"workspace.yaw_lower_deg": [25.0, 0.0]}, "N_req is empty"),
])
def test_bad_specifications_exit_2_with_one_line(tmp_path, capsys, changes, message):
    spec = coarse_spec(tmp_path / "spec.yaml", changes)
    assert main([str(spec), "--out", str(tmp_path / "r.json"), "--quiet"]) == 2
    error = capsys.readouterr().err
    assert message in error and "Traceback" not in error and error.count("\n") == 1
    assert not (tmp_path / "r.json").exists()


def test_a_requirement_no_placement_meets_exits_3_and_keeps_the_curve(tmp_path, capsys):
    spec = coarse_spec(tmp_path / "spec.yaml", {"wrench_requirement.lower": [-120.0, -8.0, -2.0],
                                                "wrench_requirement.upper": [120.0, 8.0, 2.0]})
    out = tmp_path / "r.json"
    assert main([str(spec), "--out", str(out), "--quiet"]) == 3
    error = capsys.readouterr().err
    assert "no placement meets the requirements" in error and "Traceback" not in error
    result = json.loads(out.read_text())
    assert "no placement meets" in result["error"] and not any(result["cost_curve"]["admissible"])
    # The reference configurations cannot meet it either, and say so.
    assert all("not wrench feasible" in item["reason"]
               for item in result["reference_configurations"])


def test_zero_length_cable_in_a_reference_configuration_is_named(tmp_path):
    spec = coarse_spec(tmp_path / "spec.yaml",
                       {"actuator_configuration_1.exit_x": [0.175, 3.25, -3.25, -3.25],
                        "actuator_configuration_1.exit_y": [0.95, -3.25, -3.25, 3.25]})
    out = tmp_path / "r.json"
    assert main([str(spec), "--out", str(out), "--quiet"]) == 0
    result = json.loads(out.read_text())
    reference = result["reference_configurations"][0]
    assert not reference["admissible"] and "zero length" in reference["reason"]
    example = {item["name"]: item for item in result["example_1"]}
    assert "zero length" in example["platform_configuration_1"]["error"]


def test_module_entry_point_and_missing_file(tmp_path):
    missing = subprocess.run([sys.executable, "-m", "reathm_allocation.placement.cli",
                              str(tmp_path / "nope.yaml"), "--out", str(tmp_path / "r.json")],
                             capture_output=True, text=True, timeout=120)
    assert missing.returncode == 2
    assert "not found" in missing.stderr and "Traceback" not in missing.stderr
    spec = coarse_spec(tmp_path / "spec.yaml",
                       {"search.parameter_step": 2.25, "search.refine_step": 2.25})
    run = subprocess.run([sys.executable, "-m", "reathm_allocation.placement.cli", str(spec),
                          "--out", str(tmp_path / "r.json"), "--workers", "2"],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert "coarse search [" in run.stderr and "prioritisation_2:" in run.stderr
    assert json.loads((tmp_path / "r.json").read_text())["workers"] == 2
