# A two-camera rig (docs/datasets.md, "Rig and log"). Camera frame: OpenCV (x right, y down, z forward).
# Ego frame: x forward, y left, z up; this team's ego origin is the rear axle centre, 0.35 m above the road.
ego_z_offset: 0.35            # the ego origin's height above the road, added to every ego z
cameras:
  - name: CAM_FRONT
    width: 1920
    height: 1080
    fx: 1260.0
    fy: 1260.0
    cx: 960.0
    cy: 540.0
    rotation:                 # cam -> ego, 3x3 (columns: the camera's x, y, z axes in the ego frame)
      - [0.0, 0.0, 1.0]
      - [-1.0, 0.0, 0.0]
      - [0.0, -1.0, 0.0]
    translation: [1.70, 0.00, 1.20]   # metres, ego frame
    distortion: [-0.12, 0.03, 0.0, 0.0, 0.0]   # OpenCV k1, k2, p1, p2, k3 (optional)
  - name: CAM_BACK
    width: 1920
    height: 1080
    K: [[1260.0, 0.0, 960.0], [0.0, 1260.0, 540.0], [0.0, 0.0, 1.0]]
    quaternion: [0.5, -0.5, -0.5, 0.5]  # cam -> ego (w, x, y, z): looking backwards
    translation: [-0.90, 0.00, 1.25]
