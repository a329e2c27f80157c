"""The helpers every layer shares (udga.utils): strict JSON files, SHA-256, markdown tables,
de-normalisation, parameter counts."""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
from torch import nn

from udga.utils.files import sha256_file, write_json
from udga.utils.markdown import markdown_table
from udga.utils.tensors import denormalize, parameter_counts


def test_write_json_is_strict_and_plain(tmp_path):
    obj = {"nan": float("nan"), "inf": -math.inf, "np": np.float32(0.5), "int": np.int64(3), "arr": np.arange(2),
           "path": Path("a/b"), "tuple": (1, 2.0), "nested": [{"x": np.nan}]}
    path = write_json(obj, tmp_path / "new" / "m.json")
    text = path.read_text()
    assert path == tmp_path / "new" / "m.json" and text.endswith("}\n") and "NaN" not in text and "Infinity" not in text
    assert json.loads(text) == {"nan": None, "inf": None, "np": 0.5, "int": 3, "arr": [0, 1], "path": "a/b",
                                "tuple": [1, 2.0], "nested": [{"x": None}]}
    assert [p.name for p in path.parent.iterdir()] == ["m.json"]  # the temporary file is gone


def test_write_json_names_the_file_when_it_cannot(tmp_path):
    with pytest.raises(TypeError, match=r"m\.json.*object"):
        write_json({"x": object()}, tmp_path / "m.json")
    assert not (tmp_path / "m.json").exists()


def test_sha256_file_reads_in_chunks(tmp_path):
    data = bytes(range(256)) * 5000
    (tmp_path / "f").write_bytes(data)
    assert sha256_file(tmp_path / "f") == sha256_file(tmp_path / "f", chunk=1000) == hashlib.sha256(data).hexdigest()


def test_markdown_table_pads_short_rows_and_rejects_long_ones():
    text = markdown_table(["a", "b", "c"], [[1, "x", None], ["only"]])
    assert text == "| a | b | c |\n|---|---|---|\n| 1 | x | None |\n| only | | |"
    with pytest.raises(ValueError, match="4 cells, the header 3"):
        markdown_table(["a", "b", "c"], [[1, 2, 3, 4]])


def test_denormalize_inverts_the_normalisation_and_clamps():
    mean, std = (0.485, 0.456, 0.406), (0.229, 0.224, 0.225)
    rgb = torch.rand(2, 6, 3, 8, 10)
    m, s = torch.tensor(mean).view(3, 1, 1), torch.tensor(std).view(3, 1, 1)
    torch.testing.assert_close(denormalize((rgb - m) / s, mean, std), rgb)
    assert denormalize((rgb[0] - m) / s, mean, std).shape == (6, 3, 8, 10)  # any leading dims
    out = denormalize(torch.full((1, 3, 2, 2), 100.0), mean, std)
    assert float(out.max()) == 1.0 and float(denormalize(torch.full((1, 3, 2, 2), -100.0), mean, std).min()) == 0.0


def test_parameter_counts_total_and_trainable():
    model = nn.Sequential(nn.Linear(3, 4), nn.Linear(4, 2))  # 16 + 10 parameters
    model[0].weight.requires_grad_(False)
    assert parameter_counts(model) == {"total": 26, "trainable": 14}
