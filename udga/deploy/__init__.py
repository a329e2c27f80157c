"""Deployment without torch: what a vehicle computer runs beside an exported ONNX file.

Modules: ``rig.py`` (a rig's calibration as the network sees it, compared exactly with the one a file was
exported for), ``runtime.py`` (:class:`udga.deploy.runtime.Runtime`: the evaluation's image transform and
undistortion, ONNX Runtime, box decoding and circle NMS), ``infer.py`` (``tools/infer.py --onnx``: rig_log roots
through the runtime). ``rig.py`` and ``runtime.py`` import the standard library, numpy, OpenCV and onnxruntime
only; ``infer.py`` adds udga's torch-free readers and writers (rig_log, the nuScenes results file). Nothing here,
nor anything it imports, imports torch (``tests/test_architecture.py``, ``tests/test_deploy_runtime.py``). The
export side (``udga.engine.export``, torch) builds on these.
"""
