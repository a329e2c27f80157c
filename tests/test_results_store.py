"""The results files' packed bootstrap draws (udga.results.store): exactly the floats a JSON list gave back."""

from __future__ import annotations

import json

import numpy as np
import pytest

from udga.results.store import pack_draws, read_results_file, unpack_draws, write_results_file


def test_packed_draws_read_back_as_the_json_floats_bit_for_bit():
    rng = np.random.default_rng(0)
    draws = [round(float(v), 4) for v in rng.normal(0.3, 0.5, 1000)] + [None, 0.0, -0.0001, 3.6502]
    via_json = json.loads(json.dumps(draws))  # what a plain-list file gives back
    assert unpack_draws(pack_draws(draws)) == via_json
    assert all(type(a) is type(b) for a, b in zip(unpack_draws(pack_draws(draws)), via_json))
    with pytest.raises(ValueError, match="int32"):
        pack_draws([1e6])
    with pytest.raises(ValueError, match="unknown string"):
        unpack_draws("z:abc")


def test_a_plain_list_file_reads_and_the_next_write_packs_it(tmp_path):
    rec = {"row": "DT", "seed": 0, "source": {"nds_star": 0.3, "draws": {"nds_star": [0.3012, None, 0.2999]}},
           "target": {"nds_star": 0.2}}
    data = {"table": "t", "rows": [rec], "pending": []}
    path = tmp_path / "t.json"
    path.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    assert read_results_file(path) == data
    write_results_file(path, read_results_file(path))
    raw = json.loads(path.read_text())
    assert isinstance(raw["rows"][0]["source"]["draws"]["nds_star"], str)
    assert read_results_file(path) == data and raw["rows"][0]["target"] == {"nds_star": 0.2}


def _add_many(path: str, writer: int, count: int, start) -> None:
    from udga.results.store import add_record

    start.wait(60)
    for i in range(count):
        add_record(path, {"row": f"w{writer}", "seed": i, "target": {"nds_star": 0.1}})


def test_processes_adding_to_one_file_at_once_lose_no_record(tmp_path):
    """Four processes, started together, each add 30 records to the same results file (as the rig matrix of two
    tasks does): the lock makes their read-change-write cycles take turns, so all 120 are there. Without it, a writer
    that read before another wrote drops that record (or two writers clash on the temporary file)."""
    import multiprocessing

    path = tmp_path / "rigmatrix.json"
    ctx = multiprocessing.get_context("spawn")
    start = ctx.Barrier(4)
    procs = [ctx.Process(target=_add_many, args=(str(path), w, 30, start)) for w in range(4)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(60)
    assert [p.exitcode for p in procs] == [0, 0, 0, 0]
    got = {(r["row"], r["seed"]) for r in read_results_file(path)["rows"]}
    assert got == {(f"w{w}", i) for w in range(4) for i in range(30)}
