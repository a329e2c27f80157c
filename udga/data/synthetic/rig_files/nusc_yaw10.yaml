# Side cameras turned outwards for the rig matrix: left cameras 10 degrees to the left, right ones to the right
# (CAM_FRONT and CAM_BACK unchanged; see nusc_height.yaml for yaw_outward's sign rule).
name: nusc_yaw10
base: nusc
shift: {yaw_outward: 10.0}
