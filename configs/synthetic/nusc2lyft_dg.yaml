# Synthetic nusc -> lyft, DG: L_ov + L_p + extrinsic (BEV rotation) augmentation, no LiDAR depth (L_d off), on the CPU
# budget of configs/synthetic/tasks/nusc2lyft.yaml.   python tools/train.py configs/synthetic/nusc2lyft_dg.yaml
base: [../model/cpu_tiny.yaml, tasks/nusc2lyft.yaml, methods/dg.yaml]
