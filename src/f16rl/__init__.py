"""f16rl: (hierarchical) reinforcement learning of F-16 longitudinal flight control.

Package layout (dependencies point down this list, never up):

- ``errors``, ``hierarchy``  the exception family; the vocabulary (layers of the hierarchy,
                  the learning strategies) every module uses (it needs only model.states)
- ``aircraft``    JSBSim F-16 assembly, property names, trim, linearisation
- ``model``       the paper's 9-state linear model and trim files
- ``plants``      one plant interface: "linear" (RK4, 100 Hz) and "jsbsim" (6-DoF)
- ``learning``    the one learner: discretiser, Q(lambda)/SMDP agents, compiled kernels, signals,
                  scores, the learning loop, the paper's training run
- ``tasks``       gymnasium environments for the HRL layers and the flat task
- ``recording``   MCAP logging of every episode, recovery and replay
- ``experiments`` compare, paper (+ validation, report), adapt (controllers, aircraft, online
                  learning, summary, report)
- ``cli``         the ``f16rl`` command
"""

__version__ = "0.1.0"

# registers the gymnasium environments (f16rl/QDeltaE-v0, ...; see f16rl.tasks), so that
# ``import f16rl`` and the ``gymnasium.make("f16rl:f16rl/QDeltaE-v0")`` form both find them
import f16rl.tasks  # noqa: E402,F401
