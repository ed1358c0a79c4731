"""The shipped A4 example (bench/examples/a4/) is reproducible from its seed, byte for byte."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from bench.examples import A4_EXAMPLE_DIR, DEFAULT_SEED, make_a4_example
from calib.io import read_measurements, read_model

EXAMPLE = A4_EXAMPLE_DIR
BYTE_IDENTICAL = ("model.toml", "data.csv", "holdout.csv", "truth.toml")


def without_code_version(text: str) -> tuple[dict, list[str]]:
    record = json.loads(text)
    assert "code_version" in record
    del record["code_version"]
    lines = [s for s in text.splitlines() if not s.lstrip().startswith('"code_version"')]
    return record, lines


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory):
    out = tmp_path_factory.mktemp("a4")
    ex = make_a4_example(out, DEFAULT_SEED)
    return out, ex


@pytest.mark.parametrize("name", BYTE_IDENTICAL)
def test_default_seed_reproduces_the_committed_files(regenerated, name):
    out, _ = regenerated
    assert (out / name).read_bytes() == (EXAMPLE / name).read_bytes()


def test_truth_json_reproduced_apart_from_the_code_version(regenerated):
    out, _ = regenerated
    new, new_lines = without_code_version((out / "truth.json").read_text(encoding="utf-8"))
    old, old_lines = without_code_version((EXAMPLE / "truth.json").read_text(encoding="utf-8"))
    assert new == old
    assert new_lines == old_lines


def test_the_example_folder_holds_exactly_the_generated_files(regenerated):
    out, _ = regenerated
    generated = {p.name for p in out.iterdir()}
    assert generated == {*BYTE_IDENTICAL, "truth.json"}
    assert {p.name for p in EXAMPLE.iterdir()} >= generated | {"make_data.py"}


def test_different_seeds_give_different_data(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    make_a4_example(a, 1)
    make_a4_example(b, 2)
    # the nominal model does not depend on the seed; the truth and the data do
    assert (a / "model.toml").read_bytes() == (b / "model.toml").read_bytes()
    for name in ("data.csv", "holdout.csv", "truth.toml"):
        assert (a / name).read_bytes() != (b / name).read_bytes(), name
    model = read_model(a / "model.toml")
    da, db = (read_measurements(d / "data.csv", model) for d in (a, b))
    # same postures planned, but every measured position differs
    assert da.posture == db.posture and da.site == db.site
    assert np.all(np.abs(da.position - db.position) > 0)
    ta, tb = (json.loads((d / "truth.json").read_text(encoding="utf-8")) for d in (a, b))
    assert (ta["seed"], tb["seed"]) == (1, 2)
    assert ta["parameters"] != tb["parameters"]
    # and the same seed again gives the same bytes
    c = tmp_path / "c"
    make_a4_example(c, 1)
    for name in (*BYTE_IDENTICAL, "truth.json"):
        assert (c / name).read_bytes() == (a / name).read_bytes(), name


def test_truth_json_records_seed_parameters_and_instruments():
    truth = json.loads((EXAMPLE / "truth.json").read_text(encoding="utf-8"))
    assert truth["seed"] == DEFAULT_SEED == 20260101
    params = truth["parameters"]
    model = read_model(EXAMPLE / "truth.toml")
    assert len(params) == 38
    assert list(params) == list(model.parameter_names)
    # the recorded values are those of truth.toml, in its units (in, deg)
    values = model.vector() / model.unit_factors()
    for (name, v), w in zip(params.items(), values, strict=True):
        assert v == pytest.approx(w, rel=1e-15, abs=1e-300), name
    assert truth["units"] == {"length": "in", "angle": "deg"}
    # every parameter is perturbed away from the nominal one
    nominal = read_model(EXAMPLE / "model.toml")
    nominal_values = nominal.vector() / nominal.unit_factors()
    assert np.all(values != nominal_values)
    assert params["b2"] == pytest.approx(15.75, abs=0.2)
    assert params["theta01"] == pytest.approx(90.0, abs=3.0)
    inst = truth["instruments"]
    assert inst["cma_noise_per_axis"] == pytest.approx(0.001, rel=1e-12)
    assert inst["cma_noise_unit"] == "in"
    assert inst["encoder_counts_per_rev"] == 50000
    # encoder readings are whole counts in the data files
    for name in ("data.csv", "holdout.csv"):
        data = read_measurements(EXAMPLE / name, nominal)
        assert np.array_equal(data.readings, np.round(data.readings))
    assert len(read_measurements(EXAMPLE / "data.csv", nominal)) == 36 * 3
    assert len(read_measurements(EXAMPLE / "holdout.csv", nominal)) == 30 * 3


def test_make_data_script_names_the_seed():
    script = EXAMPLE / "make_data.py"
    assert script.is_file()
    text = script.read_text(encoding="utf-8")
    assert "make_a4_example" in text
    assert "DEFAULT_SEED" in text
    # the seed it documents is the one it uses
    documented = {int(s) for s in re.findall(r"seed (\d+)", text)}
    assert documented == {DEFAULT_SEED}
    compile(text, str(script), "exec")
