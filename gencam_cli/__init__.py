"""gencam: relative pose of two views of a general camera from ray correspondences.

The library is the product; ``gencam_cli.cli`` is a thin command-line skin over it.
"""

from .errors import DegenerateError, GencamError, InputError

__all__ = ["CorrespondenceSet", "DegenerateError", "GencamError", "InputError", "Pose", "RaySet"]
__version__ = "0.1.0"


def __getattr__(name):
    # The data objects need numpy: imported when first used, so that `gencam --help` (which
    # imports this package) does not pay for numpy.
    if name in ("CorrespondenceSet", "Pose", "RaySet"):
        from . import rays

        return getattr(rays, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
