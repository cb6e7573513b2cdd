"""Learning: Q-learning (one agent, c agents + management), exact evaluation, the exact
solver, Gymnasium/PettingZoo adapters and the complexity study.

Importing the package imports nothing heavy. It registers the Gymnasium environment
``sbc/AssemblyCell-v0`` when gymnasium has been imported already (``import gymnasium``
then ``import learning``); ``import learning.gym_env`` registers it in any order, and
``gymnasium.make("learning.gym_env:sbc/AssemblyCell-v0")`` imports it on the fly.
"""

import sys as _sys

if _sys.modules.get("gymnasium") is not None:  # registering is free once it is loaded
    from learning.envs import register as _register

    _register()
