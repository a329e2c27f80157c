# Synthetic lyft2nusc, DG (paper text) with the truth-minimal L_ov of methods/ovrobust.yaml (moving objects out of the
# temporal pairs, a robust residual, no prediction-dependent mask).   python tools/train.py configs/synthetic/lyft2nusc_dg_ovrobust.yaml
base: [../model/cpu_tiny.yaml, tasks/lyft2nusc.yaml, methods/dg.yaml, methods/ovrobust.yaml]
