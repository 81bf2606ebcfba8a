"""brdfkit: empirical and physically based BRDFs side by side inside Mitsuba 3.

Start with :func:`set_variant`, which finds a usable libLLVM, sets the Mitsuba
variant and registers the ``lambert`` and ``phong`` plugins.
"""

from .errors import BrdfkitError, EnvironmentProblem, ParameterError
from .variant import DEFAULT_VARIANT, SUPPORTED_VARIANTS, set_variant

__version__ = "0.1.0"

__all__ = ["set_variant", "DEFAULT_VARIANT", "SUPPORTED_VARIANTS", "BrdfkitError",
           "EnvironmentProblem", "ParameterError", "__version__"]
