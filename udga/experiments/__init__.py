"""Runs of many trainings: multirun sweeps (``sweep.py``, ``tools/train.py CONFIG -m ...``) with
their source-val table.

Import from the module that defines a name.
"""
