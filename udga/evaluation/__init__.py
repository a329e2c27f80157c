"""NDS*, mAP, TP errors, Closed Gap and nuScenes results files. Never imports models.

The public names are exported lazily (``udga.utils.lazy``): importing the config
section of this package imports no torch.
"""

from udga.utils.lazy import lazy_exports

_EXPORTS = {
    "ClassBoxes": "algo",
    "MetricCurves": "algo",
    "accumulate": "algo",
    "calc_ap": "algo",
    "calc_tp": "algo",
    "NUSCENES_DETECTION_MAP": "boxes",
    "FrameBoxes": "boxes",
    "frames_from_records": "boxes",
    "EvalProtocol": "metrics",
    "add_closed_gap": "metrics",
    "build_protocol": "metrics",
    "closed_gap": "metrics",
    "evaluate": "metrics",
    "format_table": "metrics",
    "DETECTION_NAMES": "results_io",
    "export_results": "results_io",
    "import_results": "results_io",
    "read_json": "results_io",
    "score_results_file": "runner",
}

__all__ = [
    "ClassBoxes",
    "MetricCurves",
    "accumulate",
    "calc_ap",
    "calc_tp",
    "NUSCENES_DETECTION_MAP",
    "FrameBoxes",
    "frames_from_records",
    "EvalProtocol",
    "add_closed_gap",
    "build_protocol",
    "closed_gap",
    "evaluate",
    "format_table",
    "DETECTION_NAMES",
    "export_results",
    "import_results",
    "read_json",
    "score_results_file",
]

__getattr__ = lazy_exports(__name__, _EXPORTS)
