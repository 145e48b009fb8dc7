"""kneetribo: gait → knee contact loads and velocities → mixed-EHL lubrication in a TKR.

The package is layered:

- :mod:`kneetribo.physics` — pure physical models, plain functions of NumPy arrays (SI units);
- :mod:`kneetribo.solvers` — numerical solvers built on the physics (no file I/O);
- :mod:`kneetribo.stages` — one object per modelling stage, carrying inputs and settings;
- :mod:`kneetribo.io` — readers and writers with input validation;
- :mod:`kneetribo.cli` — the ``kneetribo`` command line.
"""

__version__ = "0.1.0"
__all__ = ["__version__"]
