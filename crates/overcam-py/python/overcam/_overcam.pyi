"""Type stubs of the extension module overcam._overcam (re-exported by overcam and
overcam.aruco)."""

import os
from typing import Optional, Tuple

import numpy as np
import numpy.typing as npt

__version__: str

class Error(Exception):
    """An error from overcam: bad input (named in the message) or an internal failure."""

class ImageError(Error):
    """An image argument that is not a usable image (not a uint8 numpy array of shape HxW,
    HxWx1, HxWx3 or HxWx4, or no pixels)."""

class ParameterError(Error):
    """A parameter out of its range."""

class FileError(Error):
    """A file that cannot be read or is not in the expected format."""

class InternalError(Error):
    """A bug in overcam (a Rust panic caught before it reached Python)."""

class Dictionary:
    """A marker dictionary (cv2.aruco.Dictionary)."""

    @property
    def markerSize(self) -> int: ...
    @property
    def maxCorrectionBits(self) -> int: ...
    @property
    def name(self) -> str: ...
    @staticmethod
    def load(path: "str | os.PathLike[str]") -> "Dictionary":
        """An OpenCV dictionary YAML file (as cv2's Dictionary.writeDictionary writes)."""
    def __len__(self) -> int: ...

def getPredefinedDictionary(dict: int) -> Dictionary:
    """One of OpenCV's predefined dictionaries by its cv2.aruco.DICT_* number (0 to 21)."""

class DetectorParameters:
    """cv2.aruco.DetectorParameters: the same attribute names and defaults, plus overcam's
    minOneDimensionalModulePx and opencvArithmetic."""

    def __init__(self) -> None: ...
    adaptiveThreshWinSizeMin: int
    adaptiveThreshWinSizeMax: int
    adaptiveThreshWinSizeStep: int
    adaptiveThreshConstant: float
    minMarkerPerimeterRate: float
    maxMarkerPerimeterRate: float
    polygonalApproxAccuracyRate: float
    minCornerDistanceRate: float
    minDistanceToBorder: int
    minMarkerDistanceRate: float
    minGroupDistance: float
    cornerRefinementWinSize: int
    relativeCornerRefinmentWinSize: float
    cornerRefinementMaxIterations: int
    cornerRefinementMinAccuracy: float
    markerBorderBits: int
    perspectiveRemovePixelPerCell: int
    perspectiveRemoveIgnoredMarginPerCell: float
    maxErroneousBitsInBorderRate: float
    minOtsuStdDev: float
    errorCorrectionRate: float
    aprilTagQuadDecimate: float
    aprilTagQuadSigma: float
    aprilTagMinClusterPixels: int
    aprilTagMaxNmaxima: int
    aprilTagCriticalRad: float
    aprilTagMaxLineFitMse: float
    aprilTagMinWhiteBlackDiff: int
    aprilTagDeglitch: int
    detectInvertedMarker: bool
    useAruco3Detection: bool
    minSideLengthCanonicalImg: int
    minMarkerLengthRatioOriginalImg: float
    validBitIdThreshold: float
    minOneDimensionalModulePx: float
    opencvArithmetic: bool
    cornerRefinementMethod: int

_Corners = Tuple[npt.NDArray[np.float32], ...]

class ArucoDetector:
    """cv2.aruco.ArucoDetector; detectMarkers releases the GIL."""

    def __init__(
        self,
        dictionary: Optional[Dictionary] = None,
        detectorParams: Optional[DetectorParameters] = None,
    ) -> None: ...
    def detectMarkers(
        self, image: npt.NDArray[np.uint8]
    ) -> Tuple[_Corners, Optional[npt.NDArray[np.int32]], _Corners]:
        """(corners, ids, rejectedImgPoints) as cv2 returns them: (1, 4, 2) float32 corner
        arrays (pixels, clockwise from the top-left), ids (N, 1) int32 or None."""
    def getDictionary(self) -> Dictionary: ...
    def getDetectorParameters(self) -> DetectorParameters: ...
    def setDictionary(self, dictionary: Dictionary) -> None: ...
    def setDetectorParameters(self, detectorParameters: DetectorParameters) -> None: ...

def _panic_for_test() -> None: ...
