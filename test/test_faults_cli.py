"""The command-line tools under files that are not what they should be, and under failing
writes: one line on stderr naming the file and exit status 2 (never a traceback; reathm-cosim
keeps 1 for a failed J-3 claim); ``--out`` checked before the work starts; results written to a
temporary file beside the target and renamed, so a failed write leaves neither a truncated file
nor stray plots, and the previous good result stays."""
from __future__ import annotations

import errno
import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

import reathm_common.output as output
from reathm_common.output import (
    OutputPathError, StagedOutputs, atomic_write_text, check_output_directory, check_output_file,
)
from reathm_common.params import ParameterError, load_parameter_file

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "config"
TEST_09 = CONFIG / "scenarios" / "test_09_controller_comparison.yaml"
GRAPH = CONFIG / "graphs" / "one_dof_test_09.yaml"

#: Parameter files that are not what they should be, by what is wrong with them.
BAD_FILES = {
    "parameters_a_list": b"/**:\n  ros__parameters: [1, 2]\n",
    "recursive_alias": b"/**:\n  ros__parameters:\n    cosim: &loop {again: *loop}\n",
    "recursive_list_alias": b"/**:\n  ros__parameters:\n    a: &loop [*loop]\n",
    "binary": bytes(range(256)) * 8,
    "not_utf8": b"/**:\n  ros__parameters: {name: caf\xe9}\n",
    "not_a_mapping": b"- 1\n- 2\n",
    "invalid_yaml": b"/**:\n  ros__parameters: {a: [1,\n",
    "deeply_nested": b"[" * 20000 + b"]" * 20000,
    "directory": None,
    "missing": None,
}


def make_bad_file(directory: Path, kind: str) -> Path:
    path = directory / f"{kind}.yaml"
    if kind == "directory":
        path.mkdir()
    elif kind != "missing":
        path.write_bytes(BAD_FILES[kind])
    return path


def one_line_naming(captured: str, path: Path) -> str:
    lines = captured.strip().splitlines()
    assert len(lines) == 1, captured
    assert str(path) in lines[0] and "Traceback" not in captured
    return lines[0]


def temporaries(directory: Path) -> list[Path]:
    return [path for path in directory.iterdir() if ".tmp" in path.name]


# ------------------------------------------------------------------ the shared loader
@pytest.mark.parametrize("kind", BAD_FILES)
def test_the_parameter_loader_names_the_file(tmp_path, kind):
    path = make_bad_file(tmp_path, kind)
    with pytest.raises(ParameterError) as error:
        load_parameter_file(path)
    assert str(path) in error.value.key and "\n" not in str(error.value)


def test_aliases_are_refused_as_rcl_refuses_them(tmp_path):
    path = tmp_path / "alias.yaml"
    path.write_text("/**:\n  ros__parameters:\n    a: &x 1.0\n    b: *x\n")
    with pytest.raises(ParameterError, match=r"line 4.*aliases"):
        load_parameter_file(path)


# ------------------------------------------------------------------ reathm-cosim
@pytest.mark.parametrize("kind", BAD_FILES)
def test_cosim_refuses_a_bad_scenario_file(tmp_path, capsys, kind):
    from reathm_sim.cosim import main
    path = make_bad_file(tmp_path, kind)
    assert main([str(path), "--out", str(tmp_path / "r.json")]) == 2
    one_line_naming(capsys.readouterr().err, path)
    assert not (tmp_path / "r.json").exists()


@pytest.mark.parametrize("kind", ["parameters_a_list", "recursive_alias", "directory", "binary",
                                  "missing"])
def test_cosim_refuses_a_bad_rig_file(tmp_path, capsys, kind):
    from reathm_sim.cosim import main
    rig = make_bad_file(tmp_path, kind)
    tree = yaml.safe_load(TEST_09.read_text())
    tree["/**"]["ros__parameters"]["cosim"]["rig_file"] = str(rig)
    scenario = tmp_path / "scenario.yaml"
    scenario.write_text(yaml.safe_dump(tree))
    assert main([str(scenario), "--out", str(tmp_path / "r.json")]) == 2
    one_line_naming(capsys.readouterr().err, rig)


@pytest.fixture
def no_simulation(monkeypatch):
    import reathm_sim.cosim as cosim

    def refuse(*args, **kwargs):
        raise AssertionError("the simulation ran")

    monkeypatch.setattr(cosim, "run_scenario", refuse)


@pytest.mark.parametrize("where", ["missing_directory", "a_directory", "under_a_file"])
def test_cosim_checks_out_before_the_simulation(tmp_path, capsys, no_simulation, where):
    from reathm_sim.cosim import main
    (tmp_path / "file").write_text("x")
    out = {"missing_directory": tmp_path / "nope" / "r.json", "a_directory": tmp_path,
           "under_a_file": tmp_path / "file" / "r.json"}[where]
    assert main([str(TEST_09), "--out", str(out)]) == 2
    one_line_naming(capsys.readouterr().err, out if where == "a_directory" else out.parent)


def test_cosim_refuses_a_target_force_outside_the_bounds_instead_of_reporting_mae(
        tmp_path, capsys, monkeypatch):
    import reathm_sim.cosim as cosim_module

    def refuse(*args, **kwargs):
        raise AssertionError("the run was simulated")

    monkeypatch.setattr(cosim_module, "simulate_run", refuse)
    main = cosim_module.main
    tree = yaml.safe_load(TEST_09.read_text())
    cosim = tree["/**"]["ros__parameters"]["cosim"]
    cosim.update({"rig_file": str(CONFIG / "rigs" / "one_dof_rig.yaml"),
                  "target_force": {"mean": 100.0, "amplitude": 0.0}})
    scenario = tmp_path / "f_c_100.yaml"
    scenario.write_text(yaml.safe_dump(tree))
    assert main([str(scenario), "--out", str(tmp_path / "r.json")]) == 2
    line = one_line_naming(capsys.readouterr().err, Path("cosim.target_force.mean"))
    assert "[1, 30] N" in line and not (tmp_path / "r.json").exists()


def fake_result(passed: bool) -> dict:
    return {"scenario": "fake", "runs": [{"name": "main", "phases": [
        {"controller": "feedforward", "mae_star": 0.1}]}],
            "checks": [{"claim": "fake", "passed": passed}]}


def test_cosim_exit_1_is_a_failed_claim_and_2_bad_input(tmp_path, monkeypatch, capsys):
    import reathm_sim.cosim as cosim
    out = tmp_path / "r.json"
    monkeypatch.setattr(cosim, "run_scenario", lambda params, runs: fake_result(False))
    assert cosim.main([str(TEST_09), "--out", str(out)]) == 1
    assert json.loads(out.read_text())["scenario"] == "fake"
    monkeypatch.setattr(cosim, "run_scenario", lambda params, runs: fake_result(True))
    assert cosim.main([str(TEST_09), "--out", str(out)]) == 0
    assert temporaries(tmp_path) == []


def failing_sync(monkeypatch, suffix: str = "") -> None:
    """Writes of files ending in ``suffix`` fail as on a full disk, once written."""
    sync = output._sync_file

    def full_disk(path):
        if str(path).endswith(suffix):
            raise OSError(errno.ENOSPC, "No space left on device")
        sync(path)

    monkeypatch.setattr(output, "_sync_file", full_disk)


def test_cosim_keeps_the_previous_result_when_the_write_fails(tmp_path, monkeypatch, capsys):
    import reathm_sim.cosim as cosim
    out = tmp_path / "r.json"
    out.write_text('{"previous": "good result"}\n')
    monkeypatch.setattr(cosim, "run_scenario", lambda params, runs: fake_result(True))
    failing_sync(monkeypatch)
    assert cosim.main([str(TEST_09), "--out", str(out)]) == 2
    line = one_line_naming(capsys.readouterr().err, out)
    assert "No space left" in line
    assert json.loads(out.read_text()) == {"previous": "good result"}
    assert temporaries(tmp_path) == []


def test_cosim_writes_a_complete_result_of_a_short_run(tmp_path):
    from reathm_sim.cosim import main
    tree = yaml.safe_load(TEST_09.read_text())
    cosim = tree["/**"]["ros__parameters"]["cosim"]
    cosim.update({"rig_file": str(CONFIG / "rigs" / "one_dof_rig.yaml"), "warmup": 2.0,
                  "settle_time": 2.0})
    cosim["main"]["phase_durations"] = [4.0, 4.0, 4.0]
    scenario = tmp_path / "short.yaml"
    scenario.write_text(yaml.safe_dump(tree))
    out = tmp_path / "r.json"
    assert main([str(scenario), "--out", str(out)]) in (0, 1)
    result = json.loads(out.read_text())
    assert [phase["controller"] for phase in result["runs"][0]["phases"]] == [
        "feedforward", "predictive", "model_correcting"]
    assert all(phase["mae_star"] is not None for phase in result["runs"][0]["phases"])
    assert temporaries(tmp_path) == []


# ------------------------------------------------------------------ reathm-placement
@pytest.mark.parametrize("kind", BAD_FILES)
def test_placement_refuses_a_bad_specification_file(tmp_path, capsys, kind):
    from reathm_allocation.placement.cli import main
    path = make_bad_file(tmp_path, kind)
    assert main([str(path), "--out", str(tmp_path / "r.json"), "--quiet"]) == 2
    one_line_naming(capsys.readouterr().err, path)
    assert not (tmp_path / "r.json").exists()


@pytest.mark.parametrize("where", ["a_directory", "under_a_file"])
def test_placement_checks_out_before_the_search(tmp_path, capsys, monkeypatch, where):
    import reathm_allocation.placement.cli as cli

    def refuse(*args, **kwargs):
        raise AssertionError("the search ran")

    monkeypatch.setattr(cli, "load_problem", refuse)
    (tmp_path / "file").write_text("x")
    out = tmp_path if where == "a_directory" else tmp_path / "file" / "r.json"
    assert cli.main([str(CONFIG / "placement" / "j2_barge.yaml"), "--out", str(out),
                     "--quiet"]) == 2
    one_line_naming(capsys.readouterr().err, out if where == "a_directory" else out.parent)


def test_placement_leaves_no_plots_when_the_json_cannot_be_written(tmp_path, monkeypatch,
                                                                   capsys):
    from test_placement_cli import coarse_spec

    from reathm_allocation.placement.cli import main
    spec = coarse_spec(tmp_path / "spec.yaml", plots=True)
    out = tmp_path / "out" / "result.json"
    assert main([str(spec), "--out", str(out), "--quiet"]) == 0      # a good result first
    good = out.read_text()
    plots = sorted(path.name for path in out.parent.glob("*.png"))
    assert len(plots) == 4
    for png in out.parent.glob("*.png"):
        png.unlink()
    failing_sync(monkeypatch, ".json")
    assert main([str(spec), "--out", str(out), "--quiet"]) == 2
    assert "No space left" in capsys.readouterr().err.strip().splitlines()[-1]
    assert out.read_text() == good                          # the previous result stays
    assert list(out.parent.glob("*.png")) == []              # and no new plots were left
    assert temporaries(out.parent) == []


# ------------------------------------------------------------------ reathm-launch, reathm-demo
@pytest.mark.parametrize("kind", ["parameters_a_list", "recursive_alias", "directory", "binary",
                                  "missing", "not_utf8"])
def test_launch_and_demo_refuse_a_bad_graph_or_parameter_file(tmp_path, capsys, kind):
    from reathm_bringup.demo import main as demo
    from reathm_bringup.launch import main as launch
    path = make_bad_file(tmp_path, kind)
    assert launch([str(path), "--all"]) == 2
    one_line_naming(capsys.readouterr().err, path)
    assert launch([str(GRAPH), "--all", "--params-file", str(path)]) == 2
    one_line_naming(capsys.readouterr().err, path)
    assert demo([str(path), "--out", str(tmp_path / "run")]) == 2
    one_line_naming(capsys.readouterr().err, path)
    assert not (tmp_path / "run").exists()


# ------------------------------------------------------------------ reathm-report
@pytest.fixture(scope="module")
def small_bag(tmp_path_factory):
    """A bag with the barge rig's parameters and one pose topic."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from reathm_bringup.bagtypes import reathm_typestore
    from reathm_common.params import load_parameter_files
    path = tmp_path_factory.mktemp("faults_report") / "bag"
    params = load_parameter_files([CONFIG / "rigs" / "barge_configuration_2.yaml",
                                   CONFIG / "experiments" / "barge_surge_decay.yaml"])
    store = reathm_typestore()
    types = store.types
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        writer.set_custom_data("reathm.parameters", json.dumps(params))
        connection = writer.add_connection("/reathm/platform/pose",
                                           "geometry_msgs/msg/PoseStamped", typestore=store)
        for index in range(20):
            stamp = 100.0 + 0.005 * index
            header = types["std_msgs/msg/Header"](stamp=types["builtin_interfaces/msg/Time"](
                sec=int(stamp), nanosec=int(round((stamp % 1) * 1e9))), frame_id="basin")
            message = types["geometry_msgs/msg/PoseStamped"](
                header=header, pose=types["geometry_msgs/msg/Pose"](
                    position=types["geometry_msgs/msg/Point"](x=0.1, y=0.0, z=0.0),
                    orientation=types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0,
                                                                      w=1.0)))
            writer.write(connection, int((stamp + 0.001) * 1e9),
                         store.serialize_cdr(message, "geometry_msgs/msg/PoseStamped"))
    return path


def test_report_of_a_small_bag_is_written(small_bag, tmp_path, capsys):
    from reathm_bringup.report import main
    out = tmp_path / "report"
    assert main([str(small_bag), "--out", str(out)]) == 0
    assert json.loads((out / "summary.json").read_text())["rig"]["force_max"] == 50.0
    assert temporaries(out) == []


@pytest.mark.parametrize("kind", ["parameters_a_list", "recursive_alias", "binary", "not_utf8",
                                  "invalid_yaml", "directory"])
def test_report_refuses_a_bag_with_corrupt_metadata(tmp_path, capsys, kind):
    from reathm_bringup.report import main
    bag = tmp_path / "bag"
    bag.mkdir()
    metadata = make_bad_file(tmp_path, kind)
    metadata.rename(bag / "metadata.yaml")
    assert main([str(bag), "--out", str(tmp_path / "report")]) == 2
    one_line_naming(capsys.readouterr().err, bag)


def test_report_checks_out_before_reading_the_bag(small_bag, tmp_path, capsys, monkeypatch):
    import reathm_bringup.report as report

    def refuse(*args, **kwargs):
        raise AssertionError("the bag was read")

    monkeypatch.setattr(report, "read_run", refuse)
    out = tmp_path / "a_file"
    out.write_text("x")
    assert report.main([str(small_bag), "--out", str(out)]) == 2
    one_line_naming(capsys.readouterr().err, out)


def test_report_keeps_the_previous_summary_when_a_write_fails(small_bag, tmp_path, capsys,
                                                             monkeypatch):
    from reathm_bringup.report import main
    out = tmp_path / "report"
    out.mkdir()
    (out / "summary.json").write_text('{"previous": true}')
    failing_sync(monkeypatch)
    assert main([str(small_bag), "--out", str(out)]) == 2
    one_line_naming(capsys.readouterr().err, out)
    assert json.loads((out / "summary.json").read_text()) == {"previous": True}
    assert temporaries(out) == []


# ------------------------------------------------------------------ as a lab runs them
@pytest.mark.parametrize("module, extra", [
    ("reathm_sim.cosim", ["--out", "r.json"]),
    ("reathm_allocation.placement.cli", ["--out", "r.json"]),
    ("reathm_bringup.launch", ["--all"]),
])
@pytest.mark.parametrize("kind", ["recursive_alias", "directory"])
def test_no_traceback_from_the_real_entry_points(tmp_path, module, extra, kind):
    path = make_bad_file(tmp_path, kind)
    run = subprocess.run([sys.executable, "-m", module, str(path), *extra], cwd=tmp_path,
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 2, run.stderr
    one_line_naming(run.stderr, path)


# ------------------------------------------------------------------ the shared write helper
def test_staged_outputs_rename_together_or_not_at_all(tmp_path):
    first, second = tmp_path / "a.png", tmp_path / "b.json"
    first.write_text("old a")
    with pytest.raises(RuntimeError):
        with StagedOutputs() as outputs:
            outputs.write_text(first, "new a")
            outputs.write_text(second, "new b")
            raise RuntimeError("the work failed after the first file")
    assert first.read_text() == "old a" and not second.exists()
    assert temporaries(tmp_path) == []
    with StagedOutputs() as outputs:
        staged = outputs.stage(first)
        assert staged.parent == tmp_path and staged.suffix == ".png"
        staged.write_text("new a")
        outputs.write_text(second, "new b")
    assert (first.read_text(), second.read_text()) == ("new a", "new b")
    assert temporaries(tmp_path) == []


def test_a_failed_atomic_write_keeps_the_file(tmp_path, monkeypatch):
    target = tmp_path / "r.json"
    target.write_text("good")
    failing_sync(monkeypatch)
    with pytest.raises(OSError):
        atomic_write_text(target, "x" * 100000)
    assert target.read_text() == "good" and temporaries(tmp_path) == []


def test_output_paths_are_checked(tmp_path):
    (tmp_path / "file").write_text("x")
    assert check_output_file(tmp_path / "r.json") == tmp_path / "r.json"
    for bad in (tmp_path, tmp_path / "missing" / "r.json", tmp_path / "file" / "r.json"):
        with pytest.raises(OutputPathError):
            check_output_file(bad)
    assert check_output_directory(tmp_path / "new" / "deeper") == tmp_path / "new" / "deeper"
    assert not (tmp_path / "new").exists()               # checked, not created
    for bad in (tmp_path / "file", tmp_path / "file" / "below"):
        with pytest.raises(OutputPathError):
            check_output_directory(bad)
