"""The workcell: everything on the plant's side of the agent, and the experimenter's view of it.

- ``scenario``: the typed ``Scenario`` and its loader (``LoadScenario``), from
  ``pps_drake/scenarios/*.yaml``; ``models``: where its models live (``pps_drake/data``).
- ``workcell``: ``MakeWorkcell``, the diagram of the plant, the command path and the
  cameras, with its plant-side systems ``break_beam``, ``palmar_reflex`` and ``image_noise``
  (``callbacks``: their port callbacks that do not keep a system alive).
- ``sleeping``: objects at rest locked until something comes near (the simulator's saving).
- ``sim``: the workcell through a scripted arm motion (``pps-drake sim``).
- The experimenter's, never the agent's: ``ground_truth`` (object poses from the plant),
  ``collision`` (the collision checker) and ``experimenter`` (kinematics and the checks
  built on the collision checker).

Nothing here imports the agent, the graph or the experiments: they stand on it.
"""
