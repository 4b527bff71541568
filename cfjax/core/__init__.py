"""The pure core, which imports no MuJoCo: functions over pytrees and typed configs.

``rotations``; ``robot`` (an arm as data, the FR3 one value of it; a servoed hand); ``model``
(eqs. 1–9 and the ``Contacts`` type); ``contacts`` (the rows of J̃ and φ̃ from geometry);
``fingers`` (a hand's kinematic tree, and its palm's and fingertips' contacts); ``resting`` (an object's
resting poses and routes between them); ``optimizers`` (each with its config type); ``mpc`` (the
receding-horizon plan of any task); ``presets`` (a task's weights and planner settings);
``observation`` (what a real loop gives the controller, checked); ``logs`` and ``identify``
(logged motion and the model's parameters fitted to it); ``checks`` and ``report``.
"""
