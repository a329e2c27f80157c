# A 4-camera subset of the nusc rig for the rig matrix: the back side cameras left out (`keep`: the cameras of the
# base rig that stay, in their order there).
name: nusc_4cam
base: nusc
keep: [CAM_FRONT_LEFT, CAM_FRONT, CAM_FRONT_RIGHT, CAM_BACK]
