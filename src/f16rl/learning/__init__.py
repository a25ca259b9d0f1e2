"""The learning core: one tabular learner, in compiled kernels or plain Python.

Modules, in dependency order:

- ``discretise``    equidistant / scaled bins (Fig. 5)
- ``config``        the learning configuration (Tables 4-5), validated TOML -> frozen dataclasses
- ``signals``       the training reference and the four evaluation signals
- ``scoring``       Eq. 10 score, Eq. 11 policy change, the 98 % convergence monitor
- ``kernels``       numba whole-episode kernels and their typed interface (NamedTuple groups)
- ``plain_agents``  the same Q(lambda) / SMDP updates in plain Python (the readable statement
                    and the kernels' bit-identity yardstick)
- ``problem``       a task + strategy as the kernels' arrays; the run's random stream
- ``plain_loop``    the kernels' episodes in plain Python, around any Plant (JSBSim)
- ``learner``       :class:`~f16rl.learning.learner.Learner`: tables, schedules, stream,
                    episode and evaluation loop, on either path
- ``trainer``       :func:`~f16rl.learning.trainer.train`: one paper training run, typed result
- ``qtable_io``     Q-table files

The strategies and the hierarchy they learn are named in :mod:`f16rl.hierarchy`.
"""
