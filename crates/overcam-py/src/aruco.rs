//! `overcam.aruco`: cv2.aruco's `getPredefinedDictionary`, `Dictionary`, `DetectorParameters`
//! and `ArucoDetector.detectMarkers`, with cv2's names and cv2's output: a tuple of (1, 4, 2)
//! float32 corner arrays (clockwise from the marker's top-left, pixels), ids as an (N, 1)
//! int32 array or None, and the rejected candidates as a tuple like the corners.

use crate::image_in::{image_array, to_gray};
use crate::{message, no_panic, FileError, ImageError, InternalError, ParameterError};
use nalgebra::Point2;
use numpy::{PyArray1, PyArrayMethods};
use overcam::aruco::{
    CornerRefine, DetectError, Detection, Detector, DetectorParameters, Dictionary,
};
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use std::sync::{Arc, Mutex, PoisonError};

/// A marker dictionary (cv2.aruco.Dictionary).
#[pyclass(module = "overcam.aruco", name = "Dictionary", frozen)]
pub struct PyDictionary {
    inner: Arc<Dictionary>,
}

#[pymethods]
impl PyDictionary {
    /// Cells per marker side, without the border (cv2's `markerSize`).
    #[getter(markerSize)]
    fn marker_size(&self) -> usize {
        self.inner.marker_size()
    }

    /// Bits the decoder may correct (cv2's `maxCorrectionBits`).
    #[getter(maxCorrectionBits)]
    fn max_correction_bits(&self) -> u32 {
        self.inner.max_correction_bits()
    }

    /// overcam's name of the dictionary (`4x4_50`, or the file a custom one came from).
    #[getter]
    fn name(&self) -> String {
        self.inner.name().to_string()
    }

    /// An OpenCV dictionary YAML file (what `cv2.aruco.Dictionary.writeDictionary` writes);
    /// overcam's replacement for `Dictionary()` + `readDictionary(FileStorage(path).root())`.
    #[staticmethod]
    fn load(path: std::path::PathBuf) -> PyResult<Self> {
        let inner = Dictionary::load_file(&path)
            .map_err(|e| FileError::new_err(format!("Dictionary.load: {}", message(&e))))?;
        Ok(Self {
            inner: Arc::new(inner),
        })
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    fn __repr__(&self) -> String {
        format!(
            "overcam.aruco.Dictionary('{}', markerSize={}, {} markers)",
            self.inner.name(),
            self.inner.marker_size(),
            self.inner.len()
        )
    }
}

/// One of OpenCV's predefined dictionaries by its `cv2.aruco.DICT_*` number (0 = DICT_4X4_50
/// … 21 = DICT_ARUCO_MIP_36h12).
#[pyfunction]
#[pyo3(name = "getPredefinedDictionary")]
fn get_predefined_dictionary(dict: i64) -> PyResult<PyDictionary> {
    let names = Dictionary::predefined_names();
    let name = usize::try_from(dict)
        .ok()
        .and_then(|i| names.get(i))
        .ok_or_else(|| {
            ParameterError::new_err(format!(
                "getPredefinedDictionary: {dict} is not a predefined dictionary \
                 (cv2.aruco.DICT_* numbers 0 to {}: DICT_4X4_50 to DICT_ARUCO_MIP_36h12)",
                names.len() - 1
            ))
        })?;
    let inner = Dictionary::predefined(name)
        .map_err(|e| InternalError::new_err(format!("getPredefinedDictionary: {e}")))?;
    Ok(PyDictionary {
        inner: Arc::new(inner.clone()),
    })
}

/// The parameter struct, one Python attribute per field with cv2's camelCase name; the
/// conversion both ways names every field, so a field added to the library's
/// `DetectorParameters` does not compile until it is mapped here.
macro_rules! detector_parameters {
    ($($field:ident: $t:ty => $py:literal),* $(,)?) => {
        /// cv2.aruco.DetectorParameters: the same attribute names and defaults. Two more,
        /// overcam's own: `minOneDimensionalModulePx` (pixels per cell a one-dimensional code
        /// needs, 0 = off as OpenCV) and `opencvArithmetic` (OpenCV's float summation order in
        /// CORNER_REFINE_CONTOUR).
        #[pyclass(module = "overcam.aruco", name = "DetectorParameters", from_py_object)]
        #[derive(Clone)]
        pub struct PyDetectorParameters {
            $(
                #[pyo3(get, set, name = $py)]
                $field: $t,
            )*
            /// CORNER_REFINE_NONE (0), CORNER_REFINE_SUBPIX (1) or CORNER_REFINE_CONTOUR (2).
            #[pyo3(get, set, name = "cornerRefinementMethod")]
            corner_refinement_method: i32,
        }

        impl PyDetectorParameters {
            fn from_params(p: &DetectorParameters) -> Self {
                Self {
                    $($field: p.$field,)*
                    corner_refinement_method: p.corner_refinement_method.opencv_code(),
                }
            }

            fn to_params(&self) -> PyResult<DetectorParameters> {
                let code = self.corner_refinement_method;
                let corner_refinement_method = CornerRefine::from_opencv_code(code)
                    .ok_or_else(|| {
                        ParameterError::new_err(format!(
                            "DetectorParameters.cornerRefinementMethod = {code} is not supported: \
                             CORNER_REFINE_NONE (0), CORNER_REFINE_SUBPIX (1) or \
                             CORNER_REFINE_CONTOUR (2)"
                        ))
                    })?;
                Ok(DetectorParameters {
                    $($field: self.$field,)*
                    corner_refinement_method,
                })
            }
        }
    };
}

detector_parameters! {
    adaptive_thresh_win_size_min: i32 => "adaptiveThreshWinSizeMin",
    adaptive_thresh_win_size_max: i32 => "adaptiveThreshWinSizeMax",
    adaptive_thresh_win_size_step: i32 => "adaptiveThreshWinSizeStep",
    adaptive_thresh_constant: f64 => "adaptiveThreshConstant",
    min_marker_perimeter_rate: f64 => "minMarkerPerimeterRate",
    max_marker_perimeter_rate: f64 => "maxMarkerPerimeterRate",
    polygonal_approx_accuracy_rate: f64 => "polygonalApproxAccuracyRate",
    min_corner_distance_rate: f64 => "minCornerDistanceRate",
    min_distance_to_border: i32 => "minDistanceToBorder",
    min_marker_distance_rate: f64 => "minMarkerDistanceRate",
    min_group_distance: f32 => "minGroupDistance",
    corner_refinement_win_size: i32 => "cornerRefinementWinSize",
    relative_corner_refinment_win_size: f32 => "relativeCornerRefinmentWinSize",
    corner_refinement_max_iterations: i32 => "cornerRefinementMaxIterations",
    corner_refinement_min_accuracy: f64 => "cornerRefinementMinAccuracy",
    marker_border_bits: i32 => "markerBorderBits",
    perspective_remove_pixel_per_cell: i32 => "perspectiveRemovePixelPerCell",
    perspective_remove_ignored_margin_per_cell: f64 => "perspectiveRemoveIgnoredMarginPerCell",
    max_erroneous_bits_in_border_rate: f64 => "maxErroneousBitsInBorderRate",
    min_otsu_std_dev: f64 => "minOtsuStdDev",
    error_correction_rate: f64 => "errorCorrectionRate",
    april_tag_quad_decimate: f32 => "aprilTagQuadDecimate",
    april_tag_quad_sigma: f32 => "aprilTagQuadSigma",
    april_tag_min_cluster_pixels: i32 => "aprilTagMinClusterPixels",
    april_tag_max_nmaxima: i32 => "aprilTagMaxNmaxima",
    april_tag_critical_rad: f32 => "aprilTagCriticalRad",
    april_tag_max_line_fit_mse: f32 => "aprilTagMaxLineFitMse",
    april_tag_min_white_black_diff: i32 => "aprilTagMinWhiteBlackDiff",
    april_tag_deglitch: i32 => "aprilTagDeglitch",
    detect_inverted_marker: bool => "detectInvertedMarker",
    use_aruco3_detection: bool => "useAruco3Detection",
    min_side_length_canonical_img: i32 => "minSideLengthCanonicalImg",
    min_marker_length_ratio_original_img: f32 => "minMarkerLengthRatioOriginalImg",
    valid_bit_id_threshold: f32 => "validBitIdThreshold",
    min_one_dimensional_module_px: f64 => "minOneDimensionalModulePx",
    opencv_arithmetic: bool => "opencvArithmetic",
}

#[pymethods]
impl PyDetectorParameters {
    /// OpenCV's defaults (and overcam's for its two own fields).
    #[new]
    fn new() -> Self {
        Self::from_params(&DetectorParameters::default())
    }
}

/// cv2.aruco.ArucoDetector: a dictionary and detector parameters; `detectMarkers` runs with the
/// GIL released (calls from several threads on one detector take turns).
#[pyclass(module = "overcam.aruco", name = "ArucoDetector", frozen)]
pub struct PyArucoDetector {
    state: Mutex<Detector>,
}

fn detector(dictionary: Arc<Dictionary>, params: DetectorParameters) -> PyResult<Detector> {
    Detector::new(dictionary, params)
        .map_err(|e| ParameterError::new_err(format!("ArucoDetector: {e}")))
}

/// An empty image is the caller's image; the rest are parameters `validate` let through.
fn detect_error(e: DetectError) -> PyErr {
    match e {
        DetectError::EmptyImage { .. } => ImageError::new_err(format!("detectMarkers: {e}")),
        _ => ParameterError::new_err(format!("detectMarkers: {e}")),
    }
}

fn lock(m: &Mutex<Detector>) -> std::sync::MutexGuard<'_, Detector> {
    // A panic inside the detector (reported as overcam.InternalError) leaves only scratch buffers
    // behind, which every detection overwrites: the detector stays usable.
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

fn quad_array<'py>(py: Python<'py>, quad: &[Point2<f64>; 4]) -> PyResult<Bound<'py, PyAny>> {
    // cv2 returns the corners as float32; overcam's are f32 values widened to f64.
    let v: Vec<f32> = quad.iter().flat_map(|p| [p.x as f32, p.y as f32]).collect();
    Ok(PyArray1::from_vec(py, v).reshape([1, 4, 2])?.into_any())
}

fn detection_tuple<'py>(py: Python<'py>, d: &Detection) -> PyResult<Bound<'py, PyTuple>> {
    let corners = d
        .markers
        .iter()
        .map(|m| quad_array(py, &m.corners))
        .collect::<PyResult<Vec<_>>>()?;
    let ids = if d.markers.is_empty() {
        py.None().into_bound(py)
    } else {
        let ids = d
            .markers
            .iter()
            .map(|m| {
                i32::try_from(m.id).map_err(|_| {
                    InternalError::new_err(format!("marker id {} exceeds int32", m.id))
                })
            })
            .collect::<PyResult<Vec<i32>>>()?;
        let n = ids.len();
        PyArray1::from_vec(py, ids).reshape([n, 1])?.into_any()
    };
    let rejected = d
        .rejected
        .iter()
        .map(|q| quad_array(py, q))
        .collect::<PyResult<Vec<_>>>()?;
    PyTuple::new(
        py,
        [
            PyTuple::new(py, corners)?.into_any(),
            ids,
            PyTuple::new(py, rejected)?.into_any(),
        ],
    )
}

#[pymethods]
impl PyArucoDetector {
    /// cv2's defaults: DICT_4X4_50 and DetectorParameters().
    #[new]
    #[pyo3(signature = (dictionary = None, detectorParams = None))]
    #[allow(non_snake_case)]
    fn new(
        dictionary: Option<PyRef<'_, PyDictionary>>,
        detectorParams: Option<PyDetectorParameters>,
    ) -> PyResult<Self> {
        let dictionary = match dictionary {
            Some(d) => d.inner.clone(),
            None => Arc::new(
                Dictionary::predefined("DICT_4X4_50")
                    .map_err(|e| InternalError::new_err(format!("ArucoDetector: {e}")))?
                    .clone(),
            ),
        };
        let params = match detectorParams {
            Some(p) => p.to_params()?,
            None => DetectorParameters::default(),
        };
        Ok(Self {
            state: Mutex::new(detector(dictionary, params)?),
        })
    }

    /// Detects markers in a uint8 image: grey (HxW, HxWx1), BGR (HxWx3) or BGRA (HxWx4), any
    /// strides. Returns `(corners, ids, rejectedImgPoints)` exactly as cv2 does.
    #[pyo3(name = "detectMarkers")]
    fn detect_markers<'py>(&self, image: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyTuple>> {
        let py = image.py();
        let (array, layout) = image_array("detectMarkers", image)?;
        let readonly = array
            .try_readonly()
            .map_err(|e| ImageError::new_err(format!("detectMarkers: the image array: {e}")))?;
        let view = readonly.as_array();
        let detection = py.detach(|| {
            no_panic("ArUco detector", || {
                let gray = to_gray(&view, layout).ok_or_else(|| {
                    ImageError::new_err(format!(
                        "detectMarkers: the image of shape {:?} does not fit in memory",
                        view.shape()
                    ))
                })?;
                lock(&self.state).detect(&gray).map_err(detect_error)
            })
        })?;
        detection_tuple(py, &detection)
    }

    /// The dictionary searched.
    #[pyo3(name = "getDictionary")]
    fn get_dictionary(&self, py: Python<'_>) -> PyDictionary {
        let inner = self.with_state(py, |d| Arc::new(d.dictionary().clone()));
        PyDictionary { inner }
    }

    /// A copy of the parameters in use (changing it does not change the detector; pass it to
    /// `setDetectorParameters`).
    #[pyo3(name = "getDetectorParameters")]
    fn get_detector_parameters(&self, py: Python<'_>) -> PyDetectorParameters {
        self.with_state(py, |d| PyDetectorParameters::from_params(d.params()))
    }

    /// Replaces the dictionary.
    #[pyo3(name = "setDictionary")]
    fn set_dictionary(&self, py: Python<'_>, dictionary: PyRef<'_, PyDictionary>) -> PyResult<()> {
        let dictionary = dictionary.inner.clone();
        self.with_state(py, |d| {
            *d = detector(dictionary, d.params().clone())?;
            Ok(())
        })
    }

    /// Replaces the parameters (checked as the constructor checks them).
    #[pyo3(name = "setDetectorParameters")]
    #[allow(non_snake_case)]
    fn set_detector_parameters(
        &self,
        py: Python<'_>,
        detectorParameters: PyDetectorParameters,
    ) -> PyResult<()> {
        let params = detectorParameters.to_params()?;
        self.with_state(py, |d| {
            *d = detector(Arc::new(d.dictionary().clone()), params)?;
            Ok(())
        })
    }
}

impl PyArucoDetector {
    /// `f` on the detector, waiting for it (another thread may be detecting) with the GIL
    /// released: a thread that holds the GIL never waits for the lock, so the detecting thread
    /// can always take the GIL back.
    fn with_state<T: Send>(&self, py: Python<'_>, f: impl FnOnce(&mut Detector) -> T + Send) -> T {
        py.detach(|| f(&mut lock(&self.state)))
    }
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyDictionary>()?;
    m.add_class::<PyDetectorParameters>()?;
    m.add_class::<PyArucoDetector>()?;
    m.add_function(wrap_pyfunction!(get_predefined_dictionary, m)?)?;
    Ok(())
}
