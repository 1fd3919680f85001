"""The settings file of a weights folder (defaults.json): values of the wrong type or out
of range are refused with the file and the value (tools/fuzz_inputs.py read them as
settings that failed later, deep in the sampler)."""

import json

import pytest

from core.errors import WeightsError
from core.generate.settings import GenerationSettings


@pytest.mark.parametrize("values, message", [
    ({"steps": "10"}, "steps must be an int, got '10'"),
    ({"steps": 2.5}, "steps must be an int"),
    ({"steps": 0}, "steps must be between 1 and 1000"),
    ({"guidance": None}, "guidance must be a float, got None"),
    ({"guidance": True}, "guidance must be a float"),
    ({"cfg": -3}, "cfg must be between 0.0 and 10.0"),
    ({"gradient": 5}, "gradient must be a str"),
    ({"gradient": "sideways"}, "gradient must be 'x0' or 'input'"),
    ({"ancestral": 1}, "ancestral must be a bool"),
    ({"contact_weight": -1.0}, "contact_weight must be between 0.0 and inf"),
    ({"guidance": 1e999}, "finite"),
])
def test_a_bad_value_is_refused_with_the_file_and_the_value(tmp_path, values, message):
    (tmp_path / "defaults.json").write_text(json.dumps(values, allow_nan=True))
    with pytest.raises(WeightsError, match=message.replace("(", r"\(").replace(")", r"\)")) as info:
        GenerationSettings.read(tmp_path)
    assert "defaults.json" in str(info.value)


def test_good_values_read_and_ints_become_floats(tmp_path):
    (tmp_path / "defaults.json").write_text(json.dumps({"steps": 20, "guidance": 2, "gradient": "input"}))
    s = GenerationSettings.read(tmp_path)
    assert s.steps == 20 and s.guidance == 2.0 and isinstance(s.guidance, float) and s.gradient == "input"
    assert GenerationSettings.read(tmp_path / "missing") == GenerationSettings()
