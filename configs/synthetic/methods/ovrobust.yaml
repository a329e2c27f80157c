# The truth-minimal L_ov without a prediction-dependent mask (on top of methods/dg.yaml): moving annotated objects out
# of the temporal pairs (a mask from the labels, which no prediction can enter) and a robust residual that bounds the
# influence of the rest (depth edges at 8x20 cells, the other view seeing behind the point) while every pixel stays in
# the mean. methods/ovfix.yaml drops those pixels instead (far_tolerance): its DG run (seed 0) met the truth test but
# trained a depth of source AbsRel 3.65 (DG 1.15), its ov_valid_frac falling from 0.64 to 0.33-0.52: pixels moved into the mask.
# Chosen by the truth test (tools/depth_truth.py): log at 0.02 is truth-minimal in every row; 0.05 and 0.1 are not.
loss:
  overlap:
    static_temporal: true   # temporal pairs leave out the cells on annotated objects that moved between the key frames (batch["moving"])
    robust: log             # c log(1 + r / c) of the relative residual r: ~r below c, slowly growing beyond
    robust_scale: 0.02      # c
