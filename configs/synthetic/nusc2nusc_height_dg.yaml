# Synthetic nusc2nusc_height, DG: L_ov + L_p + extrinsic (BEV rotation) augmentation, no LiDAR depth (L_d off), on the CPU
# budget of configs/synthetic/tasks/nusc2nusc_height.yaml.   python tools/train.py configs/synthetic/nusc2nusc_height_dg.yaml
base: [../model/cpu_tiny.yaml, tasks/nusc2nusc_height.yaml, methods/dg.yaml]
