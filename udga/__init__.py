"""udga: Unified Domain Generalization and Adaptation for multi-view 3D object detection."""

__version__ = "0.1.0"

from udga.portable import apply_environment as _portable_environment

_portable_environment()  # UDGA_PORTABLE=1: the CPU kernels' environment, before anything imports torch
