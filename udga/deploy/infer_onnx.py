"""``tools/infer.py --onnx``: an exported file over rig_log roots without torch (no model code, no config).

    python tools/infer.py [CONFIG] --onnx model.onnx --root DIR [DIR ...] [--split NAME] [--out DIR]
        [--score-threshold 0.3] [--threads N] [--no-progress]

Every frame of each root must have the calibration the file was exported for (:meth:`Runtime.check_rig`, exact;
else exit 2, naming the frame, the camera and the difference). Its frames go through :class:`udga.deploy.runtime.Runtime`
(the evaluation's preprocessing, ONNX Runtime, the head's decoding). Outputs, as ``udga.deploy.infer`` writes
them, per root in ``<out>/<root folder name>/``: ``detections.jsonl`` (one line per frame, log then time order:
``frame``, ``log``, ``timestamp``, ``model`` (``onnx``), ``boxes`` in the ego frame of ``rig.yaml``, ``scores``,
``labels``, ``classes``; boxes below the threshold left out) and ``results_nusc.json`` for logs with ego poses
(every box, global frame); ``<out>/infer.json`` lists them. Pictures and videos need torch (``udga.drawing``):
run without ``--onnx`` for them. CONFIG, if given, is not read: the file's metadata holds what it needs.

This module imports numpy, OpenCV, onnxruntime, PyYAML and udga's torch-free readers (``udga.data.formats.rig_log``,
``udga.evaluation.results_io``), never torch (``tests/test_deploy_runtime.py`` runs it in a fresh process).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np

from udga.data.formats.io import DataFileError
from udga.data.formats.rig_log import RIG_FILE, RigLogReader, read_rig
from udga.data.records import FrameRecord
from udga.deploy.runtime import Runtime
from udga.evaluation.boxes import FrameBoxes
from udga.evaluation.results_io import export_results
from udga.utils.files import write_json

__all__ = ["infer_onnx", "check_root", "build_parser", "run", "wants_onnx", "out_names", "DETECTIONS_FILE",
           "RESULTS_FILE", "SUMMARY_FILE"]

DETECTIONS_FILE, RESULTS_FILE, SUMMARY_FILE = "detections.jsonl", "results_nusc.json", "infer.json"
MODEL_NAME = "onnx"


def wants_onnx(argv: Sequence[str]) -> bool:
    """Whether a ``tools/infer.py`` command line asks for the torch-free path (``--onnx``)."""
    return any(a == "--onnx" or a.startswith("--onnx=") for a in argv)


def check_root(runtime: Runtime, frame: FrameRecord, where: str) -> None:
    """:meth:`Runtime.check_rig` on the cameras of one frame record (a root's ``rig.yaml`` is one calibration)."""
    cams = frame.cameras
    runtime.check_rig([c.name for c in cams], np.stack([c.K for c in cams]), np.stack([c.cam2ego for c in cams]),
                      [(int(c.width), int(c.height)) for c in cams], [c.distortion for c in cams], where)


def out_names(roots: Sequence[str]) -> list[str]:
    """One output folder per root: its folder name, ``_2``, ``_3`` ... when repeated (as ``udga.deploy.infer``)."""
    names: list[str] = []
    for root in roots:
        stem = Path(root).resolve().name or "root"
        name, k = stem, 2
        while name in names:
            name, k = f"{stem}_{k}", k + 1
        names.append(name)
    return names


def _run_root(runtime: Runtime, reader: RigLogReader, frames: Sequence[FrameRecord], out: Path,
              threshold: float) -> dict[str, Any]:
    """Predict and write one root's frames; returns its record for ``infer.json``."""
    out.mkdir(parents=True, exist_ok=True)
    posed, results, poses, boxes_written = set(reader.posed_logs()), {}, {}, 0
    files = [out / DETECTIONS_FILE]
    with open(out / DETECTIONS_FILE, "w", encoding="utf-8") as lines:
        for fr in frames:
            det = runtime.predict({c.name: c.image_path for c in fr.cameras})
            keep = det["scores"] >= threshold
            boxes = det["boxes"][keep].astype(np.float64).reshape(-1, 7)
            boxes[:, 2] -= reader.ego_z_offset  # record ego (z = 0 on the road) -> rig.yaml's ego frame
            labels = det["labels"][keep].astype(int).tolist()
            lines.write(json.dumps({"frame": fr.frame_id, "log": fr.scene_id, "timestamp": int(fr.timestamp),
                                    "model": MODEL_NAME, "boxes": boxes.tolist(),
                                    "scores": det["scores"][keep].astype(np.float64).tolist(), "labels": labels,
                                    "classes": [runtime.classes[k] for k in labels]}) + "\n")
            boxes_written += len(labels)
            if fr.scene_id in posed:
                results[fr.frame_id] = FrameBoxes(det["boxes"].astype(np.float64), [runtime.classes[int(k)] for k in det["labels"]],
                                                  det["scores"].astype(np.float64))
                poses[fr.frame_id] = np.asarray(fr.ego2global, dtype=np.float64)
    if results:
        export_results(results, poses, out / RESULTS_FILE)
        files.append(out / RESULTS_FILE)
    return {"out": str(out), "frames": len(frames), "boxes": boxes_written, "models": {MODEL_NAME: len(frames)},
            "ego_z_offset": reader.ego_z_offset, "files": [str(f) for f in files]}


def infer_onnx(onnx: str | os.PathLike, roots: Sequence[str], out_dir: str | os.PathLike, split: Optional[str] = None,
               score_threshold: float = 0.3, threads: Optional[int] = None) -> dict[str, Any]:
    """Every frame of each rig_log root through the exported file (module docstring); every root is read and its
    calibration checked before anything is written. Returns the ``infer.json`` record."""
    start = time.perf_counter()
    runtime = Runtime(onnx, threads=threads)
    sets = []
    for root in roots:
        if not Path(root).is_dir():
            raise NotADirectoryError(f"rig log root not found: {root}")
        in_rig = {c.name for c in read_rig(os.path.join(str(root), RIG_FILE)).cameras}
        reader = RigLogReader(str(root), cameras=list(runtime.names) if set(runtime.names) <= in_rig else None)
        frames = reader.frames(split)
        for fr in frames:  # every frame: per-camera exposures (rig_log "cameras") move a camera from frame to frame
            check_root(runtime, fr, f"{root} frame {fr.frame_id}")
        sets.append((root, reader, frames))
    out = Path(out_dir)
    record: dict[str, Any] = {"onnx": str(onnx), "source": runtime.source, "roots": {}}
    for (root, reader, frames), name in zip(sets, out_names(roots)):
        record["roots"][str(root)] = _run_root(runtime, reader, frames, out / name, score_threshold)
    record["frames"] = sum(r["frames"] for r in record["roots"].values())
    record["boxes"] = sum(r["boxes"] for r in record["roots"].values())
    record["seconds"] = time.perf_counter() - start
    write_json(record, out / SUMMARY_FILE)
    return record


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="tools/infer.py --onnx", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("config", nargs="?", help="accepted for the usual command line; not read")
    p.add_argument("--onnx", required=True, metavar="FILE", help="the file of tools/export.py")
    p.add_argument("--root", nargs="+", required=True, metavar="DIR", help="rig_log root(s) of the exported rig")
    p.add_argument("--split", help="a splits.yaml key of each root (default: every log)")
    p.add_argument("--out", default="work_dirs/infer", help="output folder (default work_dirs/infer)")
    p.add_argument("--score-threshold", type=float, default=0.3, help="boxes below it are left out of detections.jsonl")
    p.add_argument("--threads", type=int, help="ONNX Runtime's threads (default: its own)")
    p.add_argument("--no-progress", action="store_true", help="accepted for the usual command line")
    return p


def run(argv: Sequence[str]) -> tuple[int, str]:
    """The ``--onnx`` command line -> (exit code, the line for stdout (code 0) or stderr). A bad input is one line
    and code 2 (a rig other than the export's, a missing file, a bad root); ``--debug`` re-raises instead."""
    args_list = list(argv)
    debug = "--debug" in args_list
    args = build_parser().parse_args([a for a in args_list if a != "--debug"])
    try:
        record = infer_onnx(args.onnx, args.root, args.out, args.split, args.score_threshold, args.threads)
    except (ValueError, FileNotFoundError, NotADirectoryError, DataFileError, ImportError) as err:
        if debug:
            raise
        return 2, f"error: {' '.join(str(err).split()) or type(err).__name__}"
    wrote = [DETECTIONS_FILE] + ([RESULTS_FILE] if any(str(f).endswith(RESULTS_FILE) for r in record["roots"].values()
                                                      for f in r["files"]) else [])
    return 0, (f"infer: {record['frames']} frames, {record['boxes']} boxes in {record['seconds']:.1f} s "
               f"({MODEL_NAME} {record['frames']}); wrote {', '.join(wrote)} under {args.out} "
               f"(listed in {Path(args.out) / SUMMARY_FILE})")
