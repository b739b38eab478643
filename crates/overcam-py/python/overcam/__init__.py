"""overcam: pure-Rust overhead-camera localization.

``overcam.aruco`` is a drop-in for the part of ``cv2.aruco`` that detects markers: swap
``cv2.aruco`` for ``overcam.aruco`` and a script's ``detectMarkers`` calls return the same
tuples, shapes and dtypes.
"""

from ._overcam import (
    Error,
    ImageError,
    InternalError,
    ParameterError,
    FileError,
    __version__,
)
from . import aruco

__all__ = [
    "Error",
    "ImageError",
    "InternalError",
    "ParameterError",
    "FileError",
    "aruco",
    "__version__",
]
