# nuScenes-like 6-camera rig (layout, FOVs and overlaps of the nuScenes data-collection car).
# Intrinsics (fx, fy, cx, cy) are pixels of the native width x height; the generator scales
# them to the requested image size. Mount (x, y, z) in metres in the ego frame (x forward,
# y left, z up, origin on the road below the rear axle); roll, pitch, yaw in DEGREES
# (yaw 0 looks along ego +x, positive yaw turns left, positive pitch looks down).
name: nusc
cameras:
  - {name: CAM_FRONT,       fx: 1266.4, fy: 1266.4, cx: 816.3, cy: 491.5, width: 1600, height: 900, x: 1.70, y: 0.016, z: 1.511, roll: 0.0, pitch: 0.0, yaw: -0.3}
  - {name: CAM_FRONT_RIGHT, fx: 1260.8, fy: 1260.8, cx: 808.0, cy: 495.3, width: 1600, height: 900, x: 1.55, y: -0.493, z: 1.496, roll: 0.0, pitch: 0.0, yaw: -55.5}
  - {name: CAM_FRONT_LEFT,  fx: 1272.6, fy: 1272.6, cx: 826.6, cy: 479.8, width: 1600, height: 900, x: 1.52, y: 0.495, z: 1.509, roll: 0.0, pitch: 0.0, yaw: 55.0}
  - {name: CAM_BACK,        fx: 809.2,  fy: 809.2,  cx: 829.2, cy: 481.8, width: 1600, height: 900, x: 0.03, y: 0.003, z: 1.579, roll: 0.0, pitch: 0.0, yaw: 180.0}
  - {name: CAM_BACK_LEFT,   fx: 1256.7, fy: 1256.7, cx: 792.1, cy: 492.8, width: 1600, height: 900, x: 1.04, y: 0.485, z: 1.591, roll: 0.0, pitch: 0.0, yaw: 110.0}
  - {name: CAM_BACK_RIGHT,  fx: 1259.5, fy: 1259.5, cx: 807.3, cy: 501.2, width: 1600, height: 900, x: 1.01, y: -0.481, z: 1.562, roll: 0.0, pitch: 0.0, yaw: -110.0}
