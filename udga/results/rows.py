"""The rows of the ``released`` stage, described once: the stage (:mod:`udga.experiments.released`) trains them and
the claims (:mod:`udga.results.claims`) compare them, both from the :class:`Row` objects here.

A row is one recipe trained for every seed into ``<work>/<task>_seed<s>/<run folder>`` from
``configs/synthetic/<task>_<config>.yaml`` with its overrides, and added to ``released_<task>.json`` under its label.
The adaptation rows (:data:`ADAPT_ROWS`) are labelled ``<prefix> on <base's label>``, the base being the DG row that
the source val split chose.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

__all__ = ["Row", "AdaptRow", "released_folder", "DT", "ORACLE", "DG_PAPER", "DG_ROBUST", "DG_RELEASED", "DT_LONG",
           "DT_FOCAL", "DT_FOCAL_SCALED", "DT_FOCAL_SCALED_LONG", "NO_LD", "NO_FOCAL", "OV_EXPECTED", "NO_YAW", "NO_OV",
           "NO_YAW_LONG", "DG_SCALED", "DG_OV_TRUTH", "MAPS_GROUND", "MAPS_INVF", "MAPS_PLUCKER", "MAPS_ALL",
           "MAPS_ALL_NO_FOCAL", "GEOMETRY_SCREEN", "HEIGHT_AUG", "HEIGHT_AUG_GROUND", "HEIGHT_SCREEN", "DG_HEIGHT", "DT_STRONGEST_2880", "DG_RELEASED_720", "DG_RELEASED_2880", "CURVE", "OURS", "DG_CANDIDATES", "PAPER_TEXT_ROWS", "RELEASED", "ROWS", "ADAPT_ROWS", "BEST_ADAPT_ROWS", "LABELS", "row_named"]


def released_folder(folder: str, weight: float) -> str:
    """The run folder of a row trained at the chosen λ_ov ``weight`` (``dg_official`` -> ``dg_official_ov1``)."""
    return f"{folder}_ov{weight:g}"


@dataclass(frozen=True)
class Row:
    """One trained row of the released stage."""

    folder: str  # run folder under the seed's work dir (with ``chosen_ov``: plus ``_ov<λ>``)
    label: str  # the row's name in the results file and in every table
    config: str  # config suffix: configs/synthetic/<task>_<config>.yaml
    overrides: tuple[str, ...] = ()  # config overrides, in this order, before the flags' own
    focal: bool = False  # add the task's focal depth (the released recipe's constant) after ``overrides``
    chosen_ov: bool = False  # add loss.overlap_weight=<the λ_ov chosen on source val> last; the folder gets its suffix
    stage_chosen: bool = False  # the stage appends overrides it chooses on the source val (ours: maps, L_ov form)

    def run_folder(self, weight: float) -> str:
        """The run folder at the chosen λ_ov ``weight`` (which only a ``chosen_ov`` row's folder names)."""
        return released_folder(self.folder, weight) if self.chosen_ov else self.folder

    def resolved_overrides(self, focal: Sequence[str], weight: float, chosen: Sequence[str] = ()) -> list[str]:
        """The row's overrides: :attr:`overrides`, then ``focal`` (the task's focal depth overrides) when
        :attr:`focal`, then ``loss.overlap_weight=<weight>`` when :attr:`chosen_ov`, then ``chosen`` (what the stage
        chose on the source val for a :attr:`stage_chosen` row; refused for another).

        Raises:
            ValueError: ``chosen`` for a row that chooses nothing.
        """
        if chosen and not self.stage_chosen:
            raise ValueError(f"row '{self.label}' chooses nothing on the source val, got {list(chosen)}")
        return [*self.overrides, *(focal if self.focal else ()),
                *([f"loss.overlap_weight={weight:g}"] if self.chosen_ov else []), *chosen]


@dataclass(frozen=True)
class AdaptRow:
    """Few-label adaptation of the source val's DG choice."""

    name: str  # the --rows name (``udga_5pct``)
    method: str  # configs/synthetic/<task>_<method>.yaml; run folder ``<method>_<split>_on_<base folder>``
    prefix: str  # label prefix: ``<prefix> on <base label>``
    split: str = "5pct"  # the target's few-label split (tools/adapt.py --split)
    overrides: tuple[str, ...] = ()  # config overrides after the base's model (a batch that the split's frames fill)

    def label(self, base: str) -> str:
        """The row's label on the DG base labelled ``base``."""
        return f"{self.prefix} on {base}"


DT = Row("dt", "Direct Transfer", "dt")
ORACLE = Row("oracle", "Oracle", "oracle")
DG_PAPER = Row("dg", "DG", "dg")  # the paper's text: L_ov + L_p + extrinsic augmentation, no LiDAR depth
DG_ROBUST = Row("dg_ovrobust", "DG, L_ov static + robust", "dg_ovrobust")  # ours: the truth-minimal L_ov
PAPER_TEXT_ROWS = (DT, ORACLE, DG_PAPER, DG_ROBUST)  # the main tables' runs

DG_RELEASED = Row("dg_official", "DG (released recipe)", "dg_official", chosen_ov=True)
# yaw copies double an epoch: DT at the released recipe's 1440 steps, so "DG beats DT" is not the longer training
DT_LONG = Row("dt_long", "DT, the released recipe's steps", "dt", ("train.epochs=20",))
DT_FOCAL = Row("dt_focal", "DT + focal", "dt", focal=True)
DT_FOCAL_SCALED = Row("dt_focal_scaled", "DT + focal, scaled camera vector", "dt",
                      ("model.depthnet.camera_norm=scaled",), focal=True)
NO_LD = Row("dg_official_no_ld", "released recipe without L_d", "dg_official", ("loss.depth_weight=0.0",),
            chosen_ov=True)
NO_FOCAL = Row("dg_official_no_focal", "released recipe without focal normalisation", "dg_official",
               ("model.depth_normalization=none",), chosen_ov=True)
OV_EXPECTED = Row("dg_official_expected", "released recipe with the paper text's L_ov form for the logits form",
                  "dg_official", ("loss.overlap.form=expected", "loss.overlap.residual=rel", "loss.overlap_weight=5.0"))
NO_YAW = Row("dg_official_no_yaw", "released recipe without yaw copies", "dg_official", ("data.augment.yaw_copies=0",),
             chosen_ov=True)
# λ_ov 0, all else kept: what L_ov itself adds to L_d + focal depth + yaw copies + the augmented camera frame
NO_OV = Row("dg_official_no_ov", "released recipe without L_ov", "dg_official", ("loss.overlap_weight=0.0",))
# the strongest DT at equal steps
DT_FOCAL_SCALED_LONG = Row("dt_focal_scaled_long", "DT + focal, scaled camera vector, the released recipe's steps",
                           "dt", ("model.depthnet.camera_norm=scaled", "train.epochs=20"), focal=True)
# the yaw-copies lever at equal steps: without the copies an epoch is half as long, so twice the epochs
NO_YAW_LONG = Row("dg_official_no_yaw_long", "released recipe without yaw copies, as many steps", "dg_official",
                  ("data.augment.yaw_copies=0", "train.epochs=20"), chosen_ov=True)
DG_SCALED = Row("dg_official_scaled", "released recipe + scaled camera vector", "dg_official",
                ("model.depthnet.camera_norm=scaled",), chosen_ov=True)
# the truth-minimal L_ov (methods/ovrobust.yaml's residual and masks on the paper text's form) in place of the logits form
DG_OV_TRUTH = Row("dg_official_ovtruth", "released recipe with the truth-minimal L_ov", "dg_official",
                  ("loss.overlap.form=expected", "loss.overlap.residual=rel", "loss.overlap.robust=log",
                   "loss.overlap.robust_scale=0.02", "loss.overlap.static_temporal=true", "loss.overlap_weight=5.0"))


def _maps(*names: str) -> str:
    return f"model.depthnet.geometry_maps=[{','.join(names)}]"


_STRONGEST = ("model.depthnet.camera_norm=scaled", "train.epochs=20")  # the strongest DT at the released recipe's steps
MAPS_GROUND = Row("dt_maps_ground", "strongest DT + ground-depth map", "dt", (*_STRONGEST, _maps("ground_depth")), focal=True)
MAPS_INVF = Row("dt_maps_invfocal", "strongest DT + inverse-focal map", "dt", (*_STRONGEST, _maps("inverse_focal")),
                focal=True)
MAPS_PLUCKER = Row("dt_maps_plucker", "strongest DT + Plücker map", "dt", (*_STRONGEST, _maps("plucker")), focal=True)
MAPS_ALL = Row("dt_maps_all", "strongest DT + all geometry maps", "dt",
               (*_STRONGEST, _maps("ground_depth", "inverse_focal", "plucker")), focal=True)
GEOMETRY_SCREEN = (MAPS_GROUND, MAPS_INVF, MAPS_PLUCKER, MAPS_ALL)  # chosen among on the source val, seed 0
# the set the source val chose on both synthetic tasks (all three maps), without focal normalisation: does the ground
# depth, in metres, replace the focal-normalised bins? (a fixed row, so its label stays true whatever a rerun chooses)
MAPS_ALL_NO_FOCAL = Row("dt_maps_all_no_focal", "strongest DT + all geometry maps, without focal normalisation", "dt",
                        MAPS_ALL.overrides)

# ours: the camera-height augmentation (udga/data/rig_height.py), each sample's world scaled vertically by a factor in
# [0.7, 1.5], exact views of a rig mounted that much lower or higher. The range was fixed before any run, from the mount
# heights of cars (about 1.4 to 2.3 m against the sources' 1.5 and 1.9 m), and is the same on both tasks
_HEIGHT = "data.augment.height_scale=[0.7,1.5]"
HEIGHT_AUG = Row("dt_height_aug", "strongest DT + camera-height augmentation", "dt", (*_STRONGEST, _HEIGHT), focal=True)
HEIGHT_AUG_GROUND = Row("dt_height_aug_ground", "strongest DT + camera-height augmentation + ground-depth map", "dt",
                        (*_STRONGEST, _HEIGHT, _maps("ground_depth")), focal=True)
HEIGHT_SCREEN = (HEIGHT_AUG, HEIGHT_AUG_GROUND)
# the same augmentation on the DG recipe with the scaled camera vector (registered before any height run had finished)
DG_HEIGHT = Row("dg_official_height", "released recipe + scaled camera vector + camera-height augmentation", "dg_official",
                ("model.depthnet.camera_norm=scaled", _HEIGHT), chosen_ov=True)

# the steps curve: the strongest DT and the released recipe at half and twice the released recipe's 1440 steps
DT_STRONGEST_2880 = Row("dt_focal_scaled_2880", "DT + focal, scaled camera vector, 2880 steps", "dt",
                        ("model.depthnet.camera_norm=scaled", "train.epochs=40"), focal=True)
DG_RELEASED_720 = Row("dg_official_720", "DG (released recipe), 720 steps", "dg_official", ("train.epochs=5",),
                      chosen_ov=True)
DG_RELEASED_2880 = Row("dg_official_2880", "DG (released recipe), 2880 steps", "dg_official", ("train.epochs=20",),
                       chosen_ov=True)
CURVE = (("strongest DT", (DT_FOCAL_SCALED, DT_FOCAL_SCALED_LONG, DT_STRONGEST_2880)),
         ("DG (released recipe)", (DG_RELEASED_720, DG_RELEASED, DG_RELEASED_2880)))  # series, its rows by steps

# ours: the released recipe + the scaled camera vector + the geometry maps the source val chose on the strongest DT
# (GEOMETRY_SCREEN, seed 0), with the L_ov form the source val prefers (the logits form at the chosen λ_ov, or the
# truth-minimal one); the stage appends both choices (udga.experiments.released.ours_choices)
OURS = Row("dg_ours", "ours: released recipe + scaled camera vector + the source val's maps and L_ov", "dg_official",
           ("model.depthnet.camera_norm=scaled",), focal=False, stage_chosen=True)
DG_CANDIDATES = (DG_RELEASED, DG_SCALED, DG_OV_TRUTH, DG_HEIGHT, OURS)  # the DG rows the source val chooses the best among

RELEASED = (DG_RELEASED, DT_LONG, DT_FOCAL, DT_FOCAL_SCALED, NO_LD, NO_FOCAL, OV_EXPECTED, NO_YAW, NO_OV,
            DT_FOCAL_SCALED_LONG, NO_YAW_LONG, DG_SCALED, DG_OV_TRUTH, *GEOMETRY_SCREEN, MAPS_ALL_NO_FOCAL, *HEIGHT_SCREEN,
            DG_HEIGHT, DT_STRONGEST_2880, DG_RELEASED_720, DG_RELEASED_2880, OURS)  # the released stage's rows: the recipe
# first, then the rows beside it

ROWS = {r.folder: r for r in (*PAPER_TEXT_ROWS, *RELEASED)}  # --rows name (the run folder) -> row
ADAPT_ROWS = {a.name: a for a in (AdaptRow("udga_5pct", "udga", "UDGA 5%"), AdaptRow("adapter_5pct", "adapter", "Adapter 5%"))}
# the same on the DG base the source val chooses among DG_CANDIDATES (udga.experiments.released.best_base), and UDGA 1 %
BEST_ADAPT_ROWS = {a.name: a for a in (AdaptRow("udga_5pct_best", "udga", "UDGA 5%"),
                                       AdaptRow("adapter_5pct_best", "adapter", "Adapter 5%"),
                                       # 1 % of the 144 train frames is 1 frame: a batch of 1, as the main table's
                                       AdaptRow("udga_1pct_best", "udga", "UDGA 1%", "1pct", ("data.batch_size=1",)))}
LABELS = {r.label: r for r in ROWS.values()}  # label -> row
if len(LABELS) != len(ROWS):
    raise ValueError("released rows: two rows share a label")


def row_named(label: str) -> Row:
    """The row labelled ``label``.

    Raises:
        ValueError: no row of the stage has that label (a claim naming it could never be read).
    """
    if label not in LABELS:
        raise ValueError(f"no row of the released stage is labelled '{label}' (labels: {sorted(LABELS)})")
    return LABELS[label]
