# The paper's CARLA "Height" target: every nusc camera raised by 0.65 m.
# A derived rig: `base` names a rig in this folder, `shift` is added to every camera's mount.
# Shift keys: x, y, z (metres), roll, pitch, yaw (DEGREES), y_outward (metres, +y for cameras
# with y > 0.05, -y for y < -0.05, none for centre cameras) and yaw_outward (DEGREES, same sign rule).
name: nusc_height
base: nusc
shift: {z: 0.65}
