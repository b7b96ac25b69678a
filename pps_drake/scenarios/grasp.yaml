# The grasp paper (Juett & Kuipers, "Learning to Grasp by Extending the Peri-Personal Space
# Graph"): one fixed RGB-D camera (160x120) facing the robot across the table.
objects:
  red_block: {x: 0.66, y: 0.30, yaw: 0.3}
cameras:
  camera0:
    name: camera0
    width: 160
    height: 120
    focal: !FovDegrees {y: 45.0}
    renderer_class: RenderEngineVtk
    background: {rgba: [0.72, 0.72, 0.74, 1.0]}
    z_near: 0.3
    z_far: 3.5
    rgb: true
    depth: true
    label: true
    X_PB:
      translation: [1.40, 0.95, 1.40]
      rotation: !Rpy {deg: [-121.17, -0.0, 129.5]}
# The fingers press with the URDF's effort limit (20 N each) on the red block's 4.5 cm side:
# at the reach scenario's 400 N/m they press with about 6 N, and a block held that way slides
# out of the hand as the arm retreats.
arm_control:
  finger_kp: 2000.0
# The grasp paper's graph (§II.A, §V.C): about 3000 nodes babbled where the arm naturally
# moves, around the postures of its recorded motions (the Learning Graph's), each joint moved
# by a normal step of sigma rad, kept where the camera sees the gripper near the surface
# beneath it; edges between nodes closer than a radius, short enough for interpolated motion
# to be safe and for a node's neighbourhood to be local (the paper gives none; 0.57 rad
# gives |N_J| near its 2720 of 3000); no swept regions (the paper plans from node percepts
# alone).
graph:
  nodes: 3000
  radius: 0.57
  sampling: natural-near-surface
  sigma: 0.35
  swept: none
