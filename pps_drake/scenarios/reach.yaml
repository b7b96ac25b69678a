# The reach paper (Juett & Kuipers, "Learning to Reach by Building a Representation of
# Peri-Personal Space"): three fixed RGB cameras (160x120) looking at the workspace from
# different sides. The agent is not given their poses (§I.D).
# The objects the experiments place (in this order; a model of a user's own with `model:`),
# standing here for `pps-drake sim`.
objects:
  yellow_cylinder: {x: 0.66, y: 0.30, yaw: 0.0}
  red_block: {x: 0.80, y: 0.62, yaw: 0.5}
  blue_tall_block: {x: 0.92, y: 0.30, yaw: 0.0}
  green_cube: {x: 0.78, y: 0.45, yaw: 0.3}
cameras:
  camera0:
    name: camera0
    width: 160
    height: 120
    focal: !FovDegrees {y: 45.0}
    renderer_class: RenderEngineVtk
    background: {rgba: [0.72, 0.72, 0.74, 1.0]}
    rgb: true
    depth: false
    label: true
    X_PB:
      translation: [1.60, 0.30, 1.30]
      rotation: !Rpy {deg: [-117.03, 0.0, 87.56]}
  camera1:
    name: camera1
    width: 160
    height: 120
    focal: !FovDegrees {y: 45.0}
    renderer_class: RenderEngineVtk
    background: {rgba: [0.72, 0.72, 0.74, 1.0]}
    rgb: true
    depth: false
    label: true
    X_PB:
      translation: [0.60, 1.30, 1.25]
      rotation: !Rpy {deg: [-114.09, -0.0, -176.42]}
  camera2:
    name: camera2
    width: 160
    height: 120
    focal: !FovDegrees {y: 45.0}
    renderer_class: RenderEngineVtk
    background: {rgba: [0.72, 0.72, 0.74, 1.0]}
    rgb: true
    depth: false
    label: true
    X_PB:
      translation: [1.25, -0.45, 1.40]
      rotation: !Rpy {deg: [-120.47, 0.0, 36.75]}
