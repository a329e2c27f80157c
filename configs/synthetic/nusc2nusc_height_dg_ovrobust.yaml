# Synthetic nusc2nusc_height, DG (paper text) with the truth-minimal L_ov of methods/ovrobust.yaml (moving objects out of the
# temporal pairs, a robust residual, no prediction-dependent mask).   python tools/train.py configs/synthetic/nusc2nusc_height_dg_ovrobust.yaml
base: [../model/cpu_tiny.yaml, tasks/nusc2nusc_height.yaml, methods/dg.yaml, methods/ovrobust.yaml]
