"""Deployment without torch: what a vehicle computer runs beside an exported ONNX file.

Modules: ``rig.py`` (a rig's calibration as the network sees it, compared exactly with the one a file was
exported for), ``runtime.py`` (the ONNX detector: the evaluation's image transform and undistortion, ONNX
Runtime, box decoding and circle NMS). Every module here imports the standard library, numpy, OpenCV and
onnxruntime only, nothing of udga outside this package and never torch (``tests/test_architecture.py``); the
export side (``udga.engine.export``, torch) builds on them.
"""
