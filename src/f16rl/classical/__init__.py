"""A classical cascaded altitude hold, designed with python-control on the linear model.

- :mod:`f16rl.classical.loops`: the control law, written once (:class:`ClassicalLoops`,
  ``loop_step``/``step``), and its TOML file; depends only on ``hierarchy`` and ``model``,
  so the compiled learning kernels can use it;
- :mod:`f16rl.classical.design`: the design method, margins, ``f16rl design``'s file;
- :mod:`f16rl.classical.controller`: :class:`ClassicalController`, flown by
  :func:`f16rl.tasks.controller.fly` like the learned controllers (imported on first use:
  it depends on ``tasks``).

``f16rl/data/classical_default.toml`` is the design for the committed trim; ``docs/classical.md``
the design note.
"""

from f16rl.classical.loops import ClassicalLoops, load_loops

__all__ = ["ClassicalController", "ClassicalLoops", "load_loops"]


def __getattr__(name: str):
    if name == "ClassicalController":
        from f16rl.classical.controller import ClassicalController

        return ClassicalController
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
