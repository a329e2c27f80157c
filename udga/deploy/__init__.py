"""Deployment: a trained checkpoint run on a team's own rig, exported for one rig, and run without torch.

A layer above ``udga.engine`` (it loads models through it; the engine never imports it). Two parts:

- with torch: ``infer.py`` (``tools/infer.py``: a checkpoint, base + adapter or base + adapter bank over rig_log
  roots), ``export.py`` (``tools/export.py``: one rig's ONNX file, kept only when ONNX Runtime agrees with PyTorch),
  ``onnx_detector.py`` (:class:`udga.deploy.onnx_detector.OnnxDetector`: an exported file on udga's batches, the
  head's decoding in PyTorch; the export's own check and the latency benchmark);
- without torch, what a vehicle computer runs beside an exported file: ``rig.py`` (a rig's calibration as the
  network sees it, compared exactly with the one a file was exported for), ``runtime.py``
  (:class:`udga.deploy.runtime.Runtime`: the evaluation's image transform and undistortion, ONNX Runtime, box
  decoding and circle NMS), ``infer_onnx.py`` (``tools/infer.py --onnx``: rig_log roots through the runtime).
  ``rig.py`` and ``runtime.py`` import the standard library, numpy, OpenCV and onnxruntime only; ``infer_onnx.py``
  adds udga's torch-free readers and writers (rig_log, the nuScenes results file). None of the three, nor anything
  they import, imports torch or udga's model code (``tests/test_architecture.py``; ``tests/test_deploy_runtime.py``
  runs them in a fresh process).

This ``__init__`` holds its docstring only, so importing the torch-free modules imports nothing else.
"""
