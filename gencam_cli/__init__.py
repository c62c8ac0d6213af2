"""gencam: relative pose of two views of a general camera from ray correspondences.

The library is the product; ``gencam_cli.cli`` is a thin command-line skin over it.
"""

from .errors import DegenerateError, GencamError, InputError
from .rays import CorrespondenceSet, Pose, RaySet

__all__ = ["CorrespondenceSet", "DegenerateError", "GencamError", "InputError", "Pose", "RaySet"]
__version__ = "0.1.0"
