"""Speed figures (``tools/benchmark.py``, docs/benchmarks.md) and the GPU check's report. Measurements,
not assertions. The op-level comparison (``voxel_pool`` against its references) stays beside its op in
``udga/ops/benchmark.py``; everything else is here:

- ``training.py``: the engine's full training step, the DG losses' share, data loading, adapter sizes;
- ``model.py``: the detector-only step on a random contract batch (``random_batch``);
- ``losses.py``: L_ov + L_p; ``evaluation.py``: the metric against the devkit, the intervals;
- ``reader.py``: the nuScenes reader on nuScenes-sized tables; ``index.py``: the frame index at metadata scale
  (cold, warm cache, the devkit); ``loader.py``: one DataLoader worker at 1600x900; ``generation.py``: the synthetic world;
- ``gpu.py``: the GPU rows (speed levers, batch sizes, 1600x900 loading, JPEG decode);
- ``rows.py``: every row of the table, in groups (``collect_rows``);
- ``gpu_check.py``: the report of ``scripts/gpu_check.sh``.

Import from the module that defines a name.
"""
