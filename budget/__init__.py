"""ins-budget: covariance analysis and error budgets for inertial navigation systems.

Importing the package holds the BLAS libraries not loaded yet to one thread (``budget.blas``).
"""

from budget import blas as _blas

__version__ = "0.1.0"

_blas.set_environment()
