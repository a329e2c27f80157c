# Synthetic waymo -> nusc, DG: L_ov + L_p + extrinsic (BEV rotation) augmentation, no LiDAR depth (L_d off), on the CPU
# budget of configs/synthetic/tasks/waymo2nusc.yaml.   python tools/train.py configs/synthetic/waymo2nusc_dg.yaml
base: [../model/cpu_tiny.yaml, tasks/waymo2nusc.yaml, methods/dg.yaml]
