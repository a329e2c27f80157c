"""NDS*, mAP, TP errors, Closed Gap and nuScenes results files. Never imports models.

Entry points, imported from the module that defines them: ``metrics.evaluate`` /
``build_protocol`` / ``EvalProtocol`` / ``closed_gap`` / ``format_table``, ``boxes.FrameBoxes``,
``results_io.export_results`` / ``import_results``, ``runner.score_results_file`` (the one
scoring path), ``algo.accumulate`` / ``calc_ap`` / ``calc_tp``; the ``eval`` config section is
``config.EvalConfig``.

This ``__init__`` imports nothing: importing the config section (``udga.evaluation.config``) runs
it and must stay standard-library only (docs/ARCHITECTURE.md, "Package ``__init__``").
"""
