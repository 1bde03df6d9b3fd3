"""reathm_common.params: parameter files read as rcl reads them; errors name the key."""
import pytest

from reathm_common.params import (
    ParameterError, get_choice, get_float, get_float_array, get_float_per_item, get_int,
    get_str_array, load_parameter_file, load_parameter_files,
)


def _file(tmp_path, text, name="p.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_nested_keys_become_dotted_names_and_node_section_wins(tmp_path):
    path = _file(tmp_path, """
/**:
  ros__parameters:
    rig:
      name: a
      force_min: 1.0
my_node:
  ros__parameters:
    rig:
      name: b
""")
    assert load_parameter_file(path) == {"rig.name": "a", "rig.force_min": 1.0}
    assert load_parameter_file(path, "my_node")["rig.name"] == "b"


def test_later_files_override_earlier(tmp_path):
    first = _file(tmp_path, "/**:\n  ros__parameters:\n    a: 1.0\n    b: 2.0\n", "1.yaml")
    second = _file(tmp_path, "/**:\n  ros__parameters:\n    b: 3.0\n", "2.yaml")
    assert load_parameter_files([first, second]) == {"a": 1.0, "b": 3.0}


def test_plain_y_is_a_boolean_like_rcl_reads_it(tmp_path):
    path = _file(tmp_path, "/**:\n  ros__parameters:\n    dofs: [x, y, yaw]\n")
    with pytest.raises(ParameterError) as error:
        load_parameter_file(path)
    assert error.value.key == "dofs" and "quote" in str(error.value)
    quoted = _file(tmp_path, '/**:\n  ros__parameters:\n    dofs: [x, "y", yaw]\n', "q.yaml")
    assert load_parameter_file(quoted)["dofs"] == ["x", "y", "yaw"]


def test_mixed_int_float_array_is_rejected_as_rcl_does(tmp_path):
    path = _file(tmp_path,
                 "/**:\n  ros__parameters:\n    rig:\n      exit_point: [4.07, 3.05, 0]\n")
    with pytest.raises(ParameterError, match="rig.exit_point"):
        load_parameter_file(path)


def test_missing_file_and_bad_yaml_name_the_file(tmp_path):
    with pytest.raises(ParameterError, match="not found"):
        load_parameter_file(tmp_path / "nope.yaml")
    with pytest.raises(ParameterError, match="not valid YAML"):
        load_parameter_file(_file(tmp_path, "/**: [unclosed"))
    with pytest.raises(ParameterError, match="ros__parameters"):
        load_parameter_file(_file(tmp_path, "/**:\n  params: {}\n", "x.yaml"))


def test_typed_getters_name_the_key():
    params = {"a": "text", "b": [1.0, float("nan")], "c": 3, "d": True, "e": ["x", "x"]}
    with pytest.raises(ParameterError, match="'a': expected a number"):
        get_float(params, "a")
    with pytest.raises(ParameterError, match=r"'b\[1\]': must be finite"):
        get_float_array(params, "b")
    with pytest.raises(ParameterError, match="'missing': missing"):
        get_float(params, "missing")
    with pytest.raises(ParameterError, match="'c': must be <= 2"):
        get_int(params, "c", maximum=2)
    with pytest.raises(ParameterError, match="'d': expected an integer"):
        get_int(params, "d")
    with pytest.raises(ParameterError, match="'e': names must be unique"):
        get_str_array(params, "e")
    with pytest.raises(ParameterError, match="must be one of"):
        get_choice(params, "a", ["linear"])
    assert get_float(params, "c") == 3.0
    assert get_float(params, "absent", 1.5) == 1.5


def test_one_number_or_one_per_item():
    params = {"one": 5, "each": [1.0, 2.0, 3.0], "zero": [1.0, 0.0, 2.0]}
    assert get_float_per_item(params, "one", 3) == [5.0, 5.0, 5.0]
    assert get_float_per_item(params, "each", 3) == [1.0, 2.0, 3.0]
    assert get_float_per_item(params, "absent", 2, 0.5) == [0.5, 0.5]
    assert get_float_per_item(params, "absent", 2, [0.5, 0.7]) == [0.5, 0.7]
    assert get_float_per_item(params, "zero", 3) == [1.0, 0.0, 2.0]


@pytest.mark.parametrize("value, problem", [
    ([1.0, 2.0], "expected 3 numbers, got 2"),
    ("5.0", "expected a number or a list of 3 numbers"),
    (True, "expected a number or a list of 3 numbers"),
    (float("inf"), "must be finite"),
    ([1.0, "x", 2.0], r"expected a number, got str"),
    ([1.0, -1.0, 2.0], r"must be > 0, got \[1.0, -1.0, 2.0\]"),
])
def test_one_number_or_one_per_item_names_the_key(value, problem):
    with pytest.raises(ParameterError, match=problem) as error:
        get_float_per_item({"k.alpha": value}, "k.alpha", 3, positive=True)
    assert error.value.key.startswith("k.alpha")
    with pytest.raises(ParameterError, match="'k.alpha': missing"):
        get_float_per_item({}, "k.alpha", 3)
