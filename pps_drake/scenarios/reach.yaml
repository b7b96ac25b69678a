# The reach paper (Juett & Kuipers, "Learning to Reach by Building a Representation of
# Peri-Personal Space"): three fixed RGB cameras (160x120) looking at the workspace from
# different sides. The agent is not given their poses (§I.D).
objects:
  yellow_cylinder: {x: 0.78, y: 0.42, yaw: 0.0}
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
      translation: [1.65, 0.40, 1.30]
      rotation: !Rpy {deg: [-115.19, 0.0, 83.86]}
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
      translation: [0.70, 1.45, 1.25]
      rotation: !Rpy {deg: [-112.31, 0.0, -178.79]}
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
      translation: [1.30, -0.30, 1.45]
      rotation: !Rpy {deg: [-120.84, 0.0, 35.94]}
