# Synthetic lyft2nusc, DG: L_ov + L_p + extrinsic (BEV rotation) augmentation, no LiDAR depth (L_d off), on the CPU
# budget of configs/synthetic/tasks/lyft2nusc.yaml.   python tools/train.py configs/synthetic/lyft2nusc_dg.yaml
base: [../model/cpu_tiny.yaml, tasks/lyft2nusc.yaml, methods/dg.yaml]
