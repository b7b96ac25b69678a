"""The PPS agent: it sees only its cameras' images and feels only its joint angles and its
gripper (the seal, ``tests/test_agent_sealed.py``); nothing here imports the workcell.

- ``system``: ``PpsAgent``, the Drake System, which carries out the shared steps of its plan
  and hands each behaviour's steps to it; ``state``: what it keeps between decisions
  (``Memory``), the trial's ``Task``, its ``status`` by name (``Status``) and its timing;
  ``steps``: the plan's typed steps (``Step``) and those every behaviour shares.
- One module per behaviour, each with its own step type, constants and handler:
  ``babble`` (random edges forward-back-forward, the looks), ``reach`` (reaching, and
  reaching while avoiding), ``grasp`` (a grasp trial: look, plan, move, retreat, let go)
  and ``servo`` (a grasp trial's closed-loop final move: ``cosine-servo``, ``closed-loop``,
  ``wrist``).
- What the behaviours use: ``perception`` (its view of the objects and of a grasp's
  target), ``grasp_planner`` (the RGB-D target view and the grasp planner, eqs. 1-4),
  ``methods`` (the grasp methods, each named once) and ``knowledge`` (the agent file: what
  it has learned).
"""
