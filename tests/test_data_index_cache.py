"""The nuScenes-schema reader's frame index: block-by-block table reading, the on-disk cache (identical frames,
invalidation, corrupt entries rebuilt), one shared reader per dataset."""

from __future__ import annotations

import dataclasses
import json
import logging
import os

import numpy as np
import pytest

from fixtures.nusc_tiny import write_nusc_tiny
from udga.data.formats import index_cache, nuscenes_reader, read_frames
from udga.data.formats import nuscenes as nuscenes_module
from udga.data.formats.index_cache import entry_path
from udga.data.formats.json_tables import TableError, read_table, token_in, unless_false
from udga.data.formats.nuscenes import NuScenesSchemaReader

LOGGER = "udga.data.formats.index_cache"


def assert_same_frames(a, b) -> None:
    """Field by field, arrays bit for bit (NaN where NaN)."""
    assert len(a) == len(b)
    for fa, fb in zip(a, b):
        for f in dataclasses.fields(fa):
            va, vb = getattr(fa, f.name), getattr(fb, f.name)
            if f.name == "cameras":
                assert len(va) == len(vb)
                for ca, cb in zip(va, vb):
                    for g in dataclasses.fields(ca):
                        x, y = getattr(ca, g.name), getattr(cb, g.name)
                        if isinstance(x, np.ndarray):
                            assert x.dtype == y.dtype and np.array_equal(x, y), (fa.frame_id, ca.name, g.name)
                        else:
                            assert x == y, (fa.frame_id, ca.name, g.name)
            elif isinstance(va, np.ndarray):
                assert va.dtype == vb.dtype and va.shape == vb.shape, (fa.frame_id, f.name)
                assert np.array_equal(va, vb, equal_nan=va.dtype.kind == "f"), (fa.frame_id, f.name)
            else:
                assert va == vb, (fa.frame_id, f.name)


@pytest.fixture()
def root(tmp_path):
    path = str(tmp_path / "nusc")
    write_nusc_tiny(path, empty_sample=(1, 2), splits={"train": ["scene-0002"], "val": ["scene-0001"]})
    return path


def _edit(root: str, table: str, fn) -> None:
    path = os.path.join(root, "v1.0-trainval", f"{table}.json")
    with open(path) as f:
        rows = json.load(f)
    fn(rows)
    with open(path, "w") as f:
        json.dump(rows, f, indent=1)


def test_cached_frames_equal_uncached_field_by_field(root, tmp_path, monkeypatch):
    cache = str(tmp_path / "cache")
    plain = NuScenesSchemaReader(root, "v1.0-trainval", index_cache="off").frames()
    plain_shifted = NuScenesSchemaReader(root, "v1.0-trainval", index_cache="off", ego_z_offset=0.5).frames("train")
    cold = NuScenesSchemaReader(root, "v1.0-trainval", index_cache=cache).frames()
    assert entry_path(tmp_path / "cache", tmp_path / "nusc" / "v1.0-trainval").is_file()

    def no_build(*args, **kwargs):
        raise AssertionError("the index was rebuilt although the cache entry is current")
    monkeypatch.setattr(nuscenes_module, "build_index", no_build)
    warm = NuScenesSchemaReader(root, "v1.0-trainval", index_cache=cache).frames()
    assert_same_frames(plain, cold)
    assert_same_frames(plain, warm)
    assert any(f.num_boxes == 0 for f in plain) and any(f.num_boxes > 1 for f in plain)  # both cases are covered
    shifted = NuScenesSchemaReader(root, "v1.0-trainval", index_cache=cache, ego_z_offset=0.5).frames("train")
    assert_same_frames(plain_shifted, shifted)
    assert not [p for p in os.listdir(cache) if p.endswith(".tmp")]  # written atomically, nothing left behind


def test_a_changed_table_invalidates_the_cache(root, tmp_path, caplog):
    cache = str(tmp_path / "cache")
    before = NuScenesSchemaReader(root, "v1.0-trainval", index_cache=cache).frames()

    def move(rows):
        rows[0]["translation"] = [rows[0]["translation"][0] + 7.0, *rows[0]["translation"][1:]]
    _edit(root, "sample_annotation", move)
    with caplog.at_level(logging.INFO, logger=LOGGER):
        after = NuScenesSchemaReader(root, "v1.0-trainval", index_cache=cache).frames()
    stale = [r for r in caplog.records if "stale" in r.getMessage() and "sample_annotation.json" in r.getMessage()]
    assert stale and all(r.levelno == logging.INFO for r in stale)  # a changed dataset is expected: no warning
    assert_same_frames(NuScenesSchemaReader(root, "v1.0-trainval", index_cache="off").frames(), after)
    moved = [np.abs(a.boxes - b.boxes).max() for a, b in zip(before, after) if a.num_boxes]
    assert max(moved) > 1.0  # the edit is visible, not the cached index


@pytest.mark.parametrize("damage", ["truncate", "garbage", "wrong_field"])
def test_a_corrupt_cache_entry_is_rebuilt_with_a_warning(root, tmp_path, caplog, damage):
    cache = tmp_path / "cache"
    ref = NuScenesSchemaReader(root, "v1.0-trainval", index_cache=str(cache)).frames()
    path = entry_path(cache, tmp_path / "nusc" / "v1.0-trainval")
    data = path.read_bytes()
    if damage == "truncate":
        path.write_bytes(data[: len(data) // 2])
    elif damage == "garbage":
        path.write_bytes(data[:100] + bytes(len(data) - 100))
    else:  # a whole, readable file whose index fails its own checks
        with np.load(path) as z:
            arrays = {k: z[k] for k in z.files}
        arrays["ann_start"] = arrays["ann_start"][:-1]
        np.savez(path, **arrays)
    with caplog.at_level(logging.WARNING):
        again = NuScenesSchemaReader(root, "v1.0-trainval", index_cache=str(cache)).frames()
    assert any("corrupt" in r.getMessage() for r in caplog.records if r.levelno == logging.WARNING)
    assert_same_frames(ref, again)
    caplog.clear()
    with caplog.at_level(logging.WARNING):  # the rebuilt entry is whole again
        NuScenesSchemaReader(root, "v1.0-trainval", index_cache=str(cache)).frames()
    assert not [r for r in caplog.records if r.levelno >= logging.WARNING]


def test_an_unwritable_cache_folder_warns_and_reads(root, tmp_path, caplog):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with caplog.at_level(logging.WARNING, logger=LOGGER):
        frames = NuScenesSchemaReader(root, "v1.0-trainval", index_cache=str(blocker / "cache")).frames()
    assert len(frames) == 6 and any("cannot write" in r.getMessage() for r in caplog.records)


def test_cache_folder_setting(monkeypatch, tmp_path):
    assert index_cache.cache_folder("off") is None
    assert index_cache.cache_folder(str(tmp_path)) == tmp_path
    monkeypatch.setenv(index_cache.CACHE_ENV, str(tmp_path / "env"))
    assert index_cache.cache_folder("") == tmp_path / "env"
    monkeypatch.delenv(index_cache.CACHE_ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert index_cache.cache_folder("") == tmp_path / "xdg" / "udga" / "index"


def test_one_reader_per_dataset_shared_by_its_splits(root):
    a = nuscenes_reader(root, "v1.0-trainval", index_cache="off")
    assert nuscenes_reader(root, "v1.0-trainval", index_cache="off") is a
    assert nuscenes_reader(root, "v1.0-trainval", index_cache="off", ego_z_offset=1.0) is not a
    assert_same_frames(read_frames("nuscenes", root, "v1.0-trainval", "train", index_cache="off"), a.frames("train"))
    _edit(root, "scene", lambda rows: rows[0].update(description="changed"))  # a new size: a new reader
    assert nuscenes_reader(root, "v1.0-trainval", index_cache="off") is not a


def _write(path, rows, **dump) -> None:
    path.write_text(json.dumps(rows, **dump), encoding="utf-8")


@pytest.mark.parametrize("dump", [{}, {"indent": 0}, {"indent": 2}, {"separators": (",", ":")}])
def test_tables_read_block_by_block_equal_a_whole_parse(tmp_path, dump):
    rows = [{"token": f"t{i}", "is_key_frame": i % 3 == 0, "v": [i, 0.5 * i], "s": "a}, {b" if i == 7 else "x"}
            for i in range(50)]
    rows.append({"token": "no_flag"})  # an absent key counts as false
    path = tmp_path / "t.json"
    _write(path, rows, **dump)
    for block in (7, 64, 1 << 20):
        got = [r for part in read_table(path, lambda rs: rs, block_bytes=block) for r in part]
        assert got == rows
        key = [r for part in read_table(path, lambda rs: [r for r in rs if r.get("is_key_frame", False)], block_bytes=block,
                                        select=unless_false("is_key_frame")) for r in part]
        assert key == [r for r in rows if r.get("is_key_frame", False)]
        some = {"t3", "t7", "t48"}
        picked = [r for part in read_table(path, lambda rs: [r for r in rs if r["token"] in some], block_bytes=block,
                                           select=token_in(some)) for r in part]
        assert [r["token"] for r in picked] == ["t3", "t7", "t48"]


def test_bad_tables_name_the_file(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text('[{"token": "a"}, {"token": ')
    with pytest.raises(TableError, match="bad.json.*not valid JSON"):
        read_table(path, lambda rs: rs, block_bytes=8)
    path.write_text('{"token": "a"}')
    with pytest.raises(TableError, match="bad.json.*JSON list"):
        read_table(path, lambda rs: rs)
    path.write_text("[]")
    assert read_table(path, lambda rs: rs, block_bytes=1) == []


ADVERSARIAL = ["a}, {b", "}, {", "{", "}", '{"token": "t9"}', 'say \"hi\"', "back\\slash\\", 'ends with \\"',
               "é 中文 🚗", "\u00e9\u4e2d", '"is_key_frame": true', "},{\"token\": \"t3\", \"is_key_frame\": true}"]


@pytest.mark.parametrize("dump", [{}, {"indent": 2}, {"separators": (",", ":")}, {"ensure_ascii": False}])
def test_selected_rows_keep_adversarial_strings_as_they_are(tmp_path, dump):
    rows = [{"token": f"t{i}", "is_key_frame": i % 2 == 0, "s": ADVERSARIAL[i % len(ADVERSARIAL)],
             **({"n": ADVERSARIAL[(i + 3) % len(ADVERSARIAL)]} if i % 5 == 0 else {})} for i in range(60)]
    path = tmp_path / "t.json"
    _write(path, rows, **dump)
    some = {"t3", "t7", "t9", "t30", "t59"}
    for block in (5, 33, 100, 700, 1 << 20):
        picked = [r for part in read_table(path, lambda rs: [r for r in rs if r["token"] in some], block_bytes=block,
                                           select=token_in(some)) for r in part]
        assert picked == [r for r in rows if r["token"] in some], block  # every value as written, not only the tokens
        key = [r for part in read_table(path, lambda rs: [r for r in rs if r.get("is_key_frame")], block_bytes=block,
                                        select=unless_false("is_key_frame")) for r in part]
        assert key == [r for r in rows if r["is_key_frame"]], block


def test_the_fixture_value_with_braces_comes_back_unaltered_without_escapes(tmp_path):
    """A piece with no backslash still takes the byte scan: the braces inside strings are told apart by quote parity."""
    rows = [{"token": f"t{i}", "s": "a}, {b" if i == 7 else "x"} for i in range(20)]
    path = tmp_path / "t.json"
    _write(path, rows)
    seen: list[int] = []

    def convert(rs: list) -> list:
        seen.append(len(rs))
        return [r for r in rs if r["token"] == "t7"]

    picked = [r for part in read_table(path, convert, select=token_in({"t7"})) for r in part]
    assert picked == [{"token": "t7", "s": "a}, {b"}] and seen == [1]  # the other 19 rows were skipped unparsed


@pytest.mark.parametrize("text", ["[1, 2, 3]", '["a", "b"]', '[{"token": "a"}, 5, {"token": "b"}]', "[[1], [2]]",
                                  '[{"token": "a", "x": {"token": "b"}}]'])
def test_lists_of_other_values_read_the_same_with_a_selector(tmp_path, text):
    path = tmp_path / "odd.json"
    path.write_text(text)
    whole = json.loads(text)
    for block in (3, 1 << 20):
        for select in (None, token_in({"a"}), unless_false("token")):
            assert [r for part in read_table(path, lambda rs: rs, block_bytes=block, select=select) for r in part] == whole
