"""Learning: environment models, Q-learning, management, evaluation, solver, RL adapters.

Importing the package registers the Gymnasium environment ``sbc/AssemblyCell-v0`` when
gymnasium is installed. It imports nothing heavy: gymnasium only, never numba; the
environment class itself is imported by ``gymnasium.make``.
"""

try:
    import gymnasium as _gymnasium  # noqa: F401  (only to learn whether it is installed)
except ImportError:  # gymnasium is optional (extra "rl"); nothing to register
    pass
else:
    from learning.envs import register as _register

    _register()
