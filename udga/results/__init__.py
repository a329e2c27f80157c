"""Result tables, their figures and the shipped checkpoints:

- ``report.py``: a run's metrics as a row of a results file (``results/synthetic/<table>.json``),
  seed means with scene-bootstrap intervals, Closed Gap, the markdown of docs/results.md;
- ``figures.py``: the tables' figures (the paper's Fig. 1 and 5, the budget curves);
- ``release.py``: released weights with a SHA-256 manifest, verified and unpacked.

Import from the module that defines a name (``from udga.results.report import aggregate``).
"""
