"""configs/models/<airframe>.toml (companion/identification/identify_model.py): the exact layout the LBMPC loads."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from companion.identification.identify_fit import SecondOrderModel
from companion.identification.identify_model import (
    ModelFile,
    ModelFileError,
    default_model_path,
    load_model_text,
    load_model_toml,
    render_model_toml,
    write_model_toml,
)

MODEL = ModelFile(
    airframe="asctec_pelican",
    source="identified",
    dt_s=0.025,
    roll=SecondOrderModel(54.05, 12.638, 54.66),
    pitch=SecondOrderModel(57.5, 13.487, 57.9),
    k_t_m_s2=21.671,
    hover_thrust_normalized=0.4543,
)


def test_layout_is_exactly_the_agreed_one() -> None:
    text = render_model_toml(MODEL, ["R^2 0.998", "", "url: udpin://127.0.0.1:14540"])
    lines = text.splitlines()
    assert lines[0] == "# configs/models/asctec_pelican.toml"
    assert lines[1:4] == ["# R^2 0.998", "#", "# url: udpin://127.0.0.1:14540"]
    body = [line.split("#")[0].rstrip() for line in lines if not line.startswith("#")]
    assert body == [
        "[model]",
        'airframe = "asctec_pelican"',
        'source = "identified"',
        "dt_s = 0.025",
        "[model.roll]",
        "n0 = 54.05",
        "d1 = 12.638",
        "d0 = 54.66",
        "[model.pitch]",
        "n0 = 57.5",
        "d1 = 13.487",
        "d0 = 57.9",
        "[model.thrust]",
        "k_t_m_s2 = 21.671",
        "hover_thrust_normalized = 0.4543",
    ]
    data = tomllib.loads(text)
    assert set(data) == {"model"} and set(data["model"]) == {"airframe", "source", "dt_s", "roll", "pitch", "thrust"}
    assert set(data["model"]["thrust"]) == {"k_t_m_s2", "hover_thrust_normalized"}


def test_write_then_load_round_trip(tmp_path: Path) -> None:
    path = default_model_path(tmp_path, "asctec_pelican")
    assert path == tmp_path / "models" / "asctec_pelican.toml"
    write_model_toml(path, MODEL, ["a comment"])
    assert load_model_toml(path) == MODEL
    write_model_toml(path, MODEL)  # replaces the file
    assert load_model_toml(path) == MODEL and not path.with_suffix(".toml.tmp").exists()


def test_six_significant_digits() -> None:
    m = ModelFile("x", "paper", 0.025, SecondOrderModel(1 / 3, 2 / 3, 1.0), MODEL.pitch, 21.0, 0.5)
    assert load_model_text(render_model_toml(m)).roll.n0 == pytest.approx(1 / 3, rel=1e-6)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"airframe": "../etc"}, "airframe name"),
        ({"source": "guessed"}, "source must be one of"),
        ({"dt_s": 0.0}, "model.dt_s"),
        ({"k_t_m_s2": -1.0}, "model.k_t_m_s2"),
        ({"hover_thrust_normalized": 1.2}, "hover_thrust_normalized"),
        ({"roll": SecondOrderModel(1.0, float("nan"), 1.0)}, "model.roll.d1"),
    ],
)
def test_invalid_values_are_refused(change: dict[str, object], message: str) -> None:
    values = {f: getattr(MODEL, f) for f in MODEL.__dataclass_fields__}
    values.update(change)
    with pytest.raises(ModelFileError, match=message):
        ModelFile(**values)  # type: ignore[arg-type]


def test_loader_errors_name_file_and_key(tmp_path: Path) -> None:
    text = render_model_toml(MODEL)
    with pytest.raises(ModelFileError, match=r"m\.toml: model\.thrust\.k_t_m_s2 must be a number"):
        load_model_text(text.replace("k_t_m_s2 = 21.671", 'k_t_m_s2 = "fast"'), "m.toml")
    with pytest.raises(ModelFileError, match=r"m\.toml: missing table \[model\.pitch\]"):
        load_model_text(text.replace("[model.pitch]", "[model.yaw]"), "m.toml")
    with pytest.raises(ModelFileError, match="not valid TOML"):
        load_model_text("[model", "m.toml")
    with pytest.raises(ModelFileError, match="not found"):
        load_model_toml(tmp_path / "none.toml")
