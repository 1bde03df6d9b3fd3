"""Unknown parameter keys (reathm_common.known_keys): a misspelt key of a rig, experiment or
scenario file stops the loader that owns its section, naming it and the closest known key; the
recorder of what a loader asked gives the parameter descriptors their type and range. The same
through the nodes over DDS: test/test_graph_safety.py."""
from __future__ import annotations

import subprocess
import sys

import pytest
import yaml

from reathm_common.known_keys import CONFIG_SECTIONS, check_known_keys, closest_key
from reathm_common.params import (
    KeyRecorder, ParameterError, get_choice, get_float, get_int, load_parameter_files,
)
from reathm_common.rig import rig_from_params
from reathm_sim.hybrid_loop import run_hybrid_loop

from conftest import REPO

RIG = REPO / "config/rigs/barge_configuration_2.yaml"
EXPERIMENT = REPO / "config/experiments/barge_surge_decay.yaml"
ONE_DOF_RIG = REPO / "config/rigs/one_dof_rig.yaml"
TEST_09 = REPO / "config/scenarios/test_09_controller_comparison.yaml"


def load_known(params, owned, loader):
    """Run ``loader`` on a recorder of ``params``, then the unknown-key check (as the nodes do)."""
    recorder = KeyRecorder(params)
    result = loader(recorder)
    check_known_keys(params, recorder.asked, owned)
    return result, recorder


def test_the_recorder_knows_every_key_asked_present_or_not_and_its_spec():
    params = KeyRecorder({"a.x": 1.5, "a.n": 3})
    assert get_float(params, "a.x", minimum=0.0, maximum=2.0) == 1.5
    assert get_float(params, "a.y", 0.25) == 0.25          # absent: asked all the same
    assert get_int(params, "a.n", minimum=1) == 3
    assert get_choice(params, "a.mode", ("fast", "slow"), "fast") == "fast"
    assert params.asked == {"a.x", "a.y", "a.n", "a.mode"}
    assert params.specs["a.x"].minimum == 0.0 and params.specs["a.x"].maximum == 2.0
    assert params.specs["a.y"].default == 0.25
    assert params.specs["a.mode"].choices == ("fast", "slow")
    assert "one of fast, slow" in params.specs["a.mode"].describe()
    assert list(params) == ["a.x", "a.n"] and "a.x" in params


def test_a_misspelt_key_of_an_owned_section_names_the_right_one():
    params = load_parameter_files([RIG])
    params["rig.winch_2.drum_radius_growht"] = 0.0
    with pytest.raises(ParameterError) as error:
        load_known(params, ("rig",), rig_from_params)
    assert error.value.key == "rig.winch_2.drum_radius_growht"
    assert "did you mean 'rig.winch_2.drum_radius_growth'?" in str(error.value)


def test_a_key_of_no_section_is_unknown_to_every_reader_with_the_section_suggested():
    params = load_parameter_files([RIG]) | {"alocation.alpha": 2.0}
    with pytest.raises(ParameterError) as error:
        load_known(params, ("rig",), rig_from_params)      # the rig's reader, not allocation's
    assert error.value.key == "alocation.alpha"
    assert "did you mean 'allocation.alpha'?" in str(error.value)


def test_keys_of_a_section_another_reader_owns_are_left_to_it():
    params = load_parameter_files([RIG, EXPERIMENT])       # allocation, numerical, sim, ...
    rig, recorder = load_known(params, ("rig",), rig_from_params)
    assert rig.cable_count == 4
    assert "allocation.alpha" not in recorder.asked        # not the rig's, and not refused


def test_an_unknown_key_far_from_any_known_one_is_named_without_a_guess():
    with pytest.raises(ParameterError) as error:
        check_known_keys({"rig.zzzzzzzzzzzzzzzzzzzzzz": 1}, {"rig.name"}, ("rig",))
    assert str(error.value) == "parameter 'rig.zzzzzzzzzzzzzzzzzzzzzz': unknown parameter"
    assert closest_key("rig.nmae", {"rig.name", "rig.cable_names"}) == "rig.name"
    with pytest.raises(ValueError, match="not in CONFIG_SECTIONS"):
        check_known_keys({}, set(), ("rigs",))
    assert "rig" in CONFIG_SECTIONS and "winch_controller" in CONFIG_SECTIONS


def test_keys_of_a_disabled_feature_are_known_not_refused():
    params = load_parameter_files([RIG, EXPERIMENT])
    params |= {"numerical.excitation.enabled": False, "numerical.excitation.frequency": 0.2,
               "allocation.slack.enabled": False, "allocation.slack.weights": [1.0, 1.0, 1.0]}
    from reathm_allocation.config import allocator_from_params
    from reathm_numerical.config import substructure_from_params
    load_known(params, ("numerical",), substructure_from_params)
    load_known(params, ("rig", "allocation"), allocator_from_params)


@pytest.mark.parametrize("misspelt, right", [
    ("experiment.setle_time", "experiment.settle_time"),          # the experiment file
    ("rig.winch_3.spring_ofset", "rig.winch_3.spring_offset"),    # the rig file
    ("in_process.pipline_delay", "in_process.pipeline_delay"),
])
def test_the_in_process_loop_stops_on_a_misspelt_key_before_it_runs(misspelt, right):
    params = load_parameter_files([RIG, EXPERIMENT]) | {misspelt: 1.0}
    with pytest.raises(ParameterError) as error:
        run_hybrid_loop(params)
    assert error.value.key == misspelt and f"did you mean '{right}'?" in str(error.value)


def test_reathm_cosim_exits_2_on_a_misspelt_key_naming_the_right_one(tmp_path):
    scenario = yaml.safe_load(TEST_09.read_text())
    parameters = scenario["/**"]["ros__parameters"]
    parameters["cosim"]["rig_file"] = str(ONE_DOF_RIG)
    parameters.setdefault("one_dof_rig", {})["initial_forse"] = 9.0
    path = tmp_path / "scenario.yaml"
    path.write_text(yaml.safe_dump(scenario))
    completed = subprocess.run(
        [sys.executable, "-m", "reathm_sim.cosim", str(path), "--out", str(tmp_path / "r.json")],
        capture_output=True, text=True, timeout=120)
    assert completed.returncode == 2, completed.stdout + completed.stderr
    assert "'one_dof_rig.initial_forse': unknown parameter; did you mean " \
           "'one_dof_rig.initial_force'?" in completed.stderr, completed.stderr
    assert "Traceback" not in completed.stderr
    assert not (tmp_path / "r.json").exists()
