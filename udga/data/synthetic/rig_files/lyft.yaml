# Lyft-Level-5-like 6-camera rig: roof-mounted (about 0.4 m higher than nusc), wider FOVs,
# a 60/120-degree layout. Same units as nusc.yaml: intrinsics in pixels of the native
# width x height, mount in metres (ego frame), roll/pitch/yaw in DEGREES.
name: lyft
cameras:
  - {name: CAM_FRONT,       fx: 1150.0, fy: 1150.0, cx: 960.0, cy: 540.0, width: 1920, height: 1080, x: 1.60, y: 0.00,  z: 1.92, roll: 0.0, pitch: 1.0, yaw: 0.0}
  - {name: CAM_FRONT_RIGHT, fx: 1050.0, fy: 1050.0, cx: 960.0, cy: 540.0, width: 1920, height: 1080, x: 1.35, y: -0.55, z: 1.90, roll: 0.0, pitch: 1.0, yaw: -60.0}
  - {name: CAM_FRONT_LEFT,  fx: 1050.0, fy: 1050.0, cx: 960.0, cy: 540.0, width: 1920, height: 1080, x: 1.35, y: 0.55,  z: 1.90, roll: 0.0, pitch: 1.0, yaw: 60.0}
  - {name: CAM_BACK,        fx: 1000.0, fy: 1000.0, cx: 960.0, cy: 540.0, width: 1920, height: 1080, x: 0.20, y: 0.00,  z: 1.95, roll: 0.0, pitch: 1.0, yaw: 180.0}
  - {name: CAM_BACK_LEFT,   fx: 1050.0, fy: 1050.0, cx: 960.0, cy: 540.0, width: 1920, height: 1080, x: 0.70, y: 0.60,  z: 1.88, roll: 0.0, pitch: 1.0, yaw: 120.0}
  - {name: CAM_BACK_RIGHT,  fx: 1050.0, fy: 1050.0, cx: 960.0, cy: 540.0, width: 1920, height: 1080, x: 0.70, y: -0.60, z: 1.88, roll: 0.0, pitch: 1.0, yaw: -120.0}
