"""A drop-in for cv2.aruco's marker detection, with cv2's names, shapes and dtypes.

>>> import overcam.aruco as aruco
>>> detector = aruco.ArucoDetector(aruco.getPredefinedDictionary(aruco.DICT_4X4_50),
...                                aruco.DetectorParameters())
>>> corners, ids, rejected = detector.detectMarkers(image)  # doctest: +SKIP
"""

from typing import TYPE_CHECKING, Optional, Tuple

from ._overcam import (
    ArucoDetector,
    DetectorParameters,
    Dictionary,
    getPredefinedDictionary,
)

if TYPE_CHECKING:
    import numpy as np
    import numpy.typing as npt

    _Quads = Tuple[npt.NDArray[np.float32], ...]
    _DetectResult = Tuple[_Quads, Optional[npt.NDArray[np.int32]], _Quads]


def detectMarkers(
    image: "npt.NDArray[np.uint8]",
    dictionary: Dictionary,
    corners: object = None,
    ids: object = None,
    parameters: "Optional[DetectorParameters]" = None,
    rejectedImgPoints: object = None,
) -> "_DetectResult":
    """cv2.aruco.detectMarkers, the function of OpenCV before 4.7: a detector for this call,
    then `ArucoDetector.detectMarkers(image)`. `corners`, `ids` and `rejectedImgPoints` are
    accepted for cv2's signature and ignored (cv2's Python binding returns new objects too)."""
    return ArucoDetector(dictionary, parameters).detectMarkers(image)


# cv2.aruco's dictionary numbers (cv2.aruco.DICT_*), in OpenCV's enum order.
DICT_4X4_50 = 0
DICT_4X4_100 = 1
DICT_4X4_250 = 2
DICT_4X4_1000 = 3
DICT_5X5_50 = 4
DICT_5X5_100 = 5
DICT_5X5_250 = 6
DICT_5X5_1000 = 7
DICT_6X6_50 = 8
DICT_6X6_100 = 9
DICT_6X6_250 = 10
DICT_6X6_1000 = 11
DICT_7X7_50 = 12
DICT_7X7_100 = 13
DICT_7X7_250 = 14
DICT_7X7_1000 = 15
DICT_ARUCO_ORIGINAL = 16
DICT_APRILTAG_16h5 = 17
DICT_APRILTAG_25h9 = 18
DICT_APRILTAG_36h10 = 19
DICT_APRILTAG_36h11 = 20
DICT_ARUCO_MIP_36h12 = 21

# cv2.aruco's corner refinement methods (CORNER_REFINE_APRILTAG = 3 is not supported).
CORNER_REFINE_NONE = 0
CORNER_REFINE_SUBPIX = 1
CORNER_REFINE_CONTOUR = 2

__all__ = [
    "ArucoDetector",
    "DetectorParameters",
    "Dictionary",
    "getPredefinedDictionary",
    "detectMarkers",
    "CORNER_REFINE_NONE",
    "CORNER_REFINE_SUBPIX",
    "CORNER_REFINE_CONTOUR",
] + [name for name in dir() if name.startswith("DICT_")]
