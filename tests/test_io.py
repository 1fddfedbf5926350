"""Atomic writes keep the old file when writing fails and leave no temporary behind."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ogmp.io import write_json, write_text


def test_write_json_serialises_numpy_and_replaces(tmp_path):
    path = write_json(tmp_path / "sub" / "a.json", {"x": np.float64(1.5), "v": np.arange(3)})
    assert json.loads(path.read_text()) == {"x": 1.5, "v": [0, 1, 2]}
    write_json(path, {"x": 2})
    assert json.loads(path.read_text()) == {"x": 2}
    assert [p.name for p in path.parent.iterdir()] == ["a.json"]


def test_a_failed_write_leaves_the_old_file(tmp_path, monkeypatch):
    path = write_text(tmp_path / "a.txt", "old")
    with pytest.raises(TypeError):
        write_json(path, {"bad": object()})
    assert path.read_text() == "old"

    def dies(self, text):  # the process "dies" half-way through writing the temporary
        open(self, "w").write(text[:2])
        raise KeyboardInterrupt

    monkeypatch.setattr("pathlib.Path.write_text", dies)
    with pytest.raises(KeyboardInterrupt):
        write_text(path, "new content")
    monkeypatch.undo()
    assert path.read_text() == "old"


def test_safe_name_makes_oracle_specs_file_safe():
    from ogmp.analysis.epsilon import epsilon_filename
    from ogmp.io import safe_name

    assert safe_name("examples/my_oracle.py:Ballistic-2") == "examples_my_oracle_py_Ballistic-2"
    assert safe_name("prev") == "prev"
    assert epsilon_filename("dive", "a/b.py:C") == "epsilon_dive_a_b_py_C.json"
