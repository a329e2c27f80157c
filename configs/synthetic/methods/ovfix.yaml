# The truth-minimal L_ov (on top of methods/dg.yaml): the masks that make the rendered true depth score below
# every wrong hypothesis (tools/depth_truth.py; tests/test_losses_truth.py; docs/results.md, "L_ov's truth test").
# Today's L_ov (methods/dg.yaml alone) scores a flat 30 m map below the truth: its temporal pairs carry the
# moving cars (a static-scene assumption they break) and the cells where the other view sees behind the point.
loss:
  overlap:
    static_temporal: true   # temporal pairs leave out the cells on annotated objects that moved between the key frames (batch["moving"])
    far_tolerance: 0.15     # drop a correspondence whose other view sees a surface > 15 % farther (depth edges at 8x20 cells, unlabelled movers)
