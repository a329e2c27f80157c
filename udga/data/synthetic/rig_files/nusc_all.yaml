# The paper's CARLA "All" target: x -0.12 m, z +0.65 m, y 0.2 m outwards and yaw 5 degrees
# outwards (left cameras to the left, right cameras to the right; the centre cameras
# CAM_FRONT and CAM_BACK get no y/yaw shift). See nusc_height.yaml for the shift keys.
name: nusc_all
base: nusc
shift: {x: -0.12, z: 0.65, y_outward: 0.2, yaw_outward: 5.0}
