"""The closed loop and its supervision: the executor, the base estimate's front end, the survey,
the hold before an entry, fine segments, and the supervisor.

It talks to an arm only through ``ta40_task.robot_interface.RobotInterface`` and knows what a real
system knows: the kinematic model, the calibrated rig, the panel CAD. It imports nothing from
``ta40_task.sim``, ``ta40_task.apps``, the environment-file schema (``ta40_task.config``) or the
fault schedule (``ta40_task.faults``); ``tests/unit/test_layers.py`` holds it to that.
"""
