"""f16rl: (hierarchical) reinforcement learning of F-16 longitudinal flight control.

Package layout (dependencies point down this list, never up):

- ``aircraft``    JSBSim F-16 assembly, property names, trim, linearisation
- ``model``       the paper's 9-state linear model and trim files
- ``plants``      one plant interface: "linear" (RK4, 100 Hz) and "jsbsim" (6-DoF)
- ``learning``    discretiser, Q(lambda)/SMDP agents, compiled kernels, signals, scores, trainer
- ``tasks``       gymnasium environments for the HRL layers and the flat task
- ``recording``   MCAP logging of every episode, recovery and replay
- ``experiments`` compare, paper, adapt
- ``cli``         the ``f16rl`` command
"""

__version__ = "0.1.0"
