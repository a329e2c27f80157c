# Waymo-like 5-camera rig: no rear view, narrow (~50 deg) FOVs at 0, +/-45 and +/-90
# degrees, mounted high (about 2.1 m). Native 1920x1080 (the 1280-high front images cropped to 16:9).
# Same units as nusc.yaml: intrinsics in pixels, mount in metres (ego frame), angles in DEGREES.
name: waymo
cameras:
  - {name: CAM_FRONT,       fx: 2060.0, fy: 2060.0, cx: 960.0, cy: 540.0, width: 1920, height: 1080, x: 1.55, y: 0.00,  z: 2.12, roll: 0.0, pitch: 0.0, yaw: 0.0}
  - {name: CAM_FRONT_LEFT,  fx: 2060.0, fy: 2060.0, cx: 960.0, cy: 540.0, width: 1920, height: 1080, x: 1.50, y: 0.10,  z: 2.12, roll: 0.0, pitch: 0.0, yaw: 45.0}
  - {name: CAM_FRONT_RIGHT, fx: 2060.0, fy: 2060.0, cx: 960.0, cy: 540.0, width: 1920, height: 1080, x: 1.50, y: -0.10, z: 2.12, roll: 0.0, pitch: 0.0, yaw: -45.0}
  - {name: CAM_SIDE_LEFT,   fx: 2060.0, fy: 2060.0, cx: 960.0, cy: 540.0, width: 1920, height: 1080, x: 1.40, y: 0.15,  z: 2.11, roll: 0.0, pitch: 0.0, yaw: 90.0}
  - {name: CAM_SIDE_RIGHT,  fx: 2060.0, fy: 2060.0, cx: 960.0, cy: 540.0, width: 1920, height: 1080, x: 1.40, y: -0.15, z: 2.11, roll: 0.0, pitch: 0.0, yaw: -90.0}
