//! Errors of the scene renderer.

use overcam::aruco::DictionaryError;
use overcam::camera::CameraError;
use overcam::localize::LocalizeError;
use overcam::pose::PoseError;
use thiserror::Error;

/// A scene or renderer that cannot be built or rendered.
#[derive(Debug, Error)]
pub enum SimError {
    /// The camera model or a projection failed.
    #[error(transparent)]
    Camera(#[from] CameraError),
    /// A marker id or dictionary problem.
    #[error(transparent)]
    Dictionary(#[from] DictionaryError),
    /// A pose could not be built.
    #[error(transparent)]
    Pose(#[from] PoseError),
    /// A rotation or rigid transform could not be computed.
    #[error(transparent)]
    Geometry(#[from] overcam::geometry::GeometryError),
    /// The localizer of the experiment cannot be built or a conversion failed.
    #[error(transparent)]
    Localize(#[from] LocalizeError),
    /// The experiment's tracker did not deliver the state of a frame.
    #[error("tracker: {reason}")]
    Tracker {
        /// What went wrong.
        reason: String,
    },
    /// A numeric scene parameter outside its allowed range.
    #[error("{name} = {value} must be {requirement}")]
    BadParameter {
        /// Which parameter.
        name: &'static str,
        /// The value given.
        value: f64,
        /// What it must be.
        requirement: &'static str,
    },
    /// [`super::Renderer::render_over`] was given a scene that does not extend the cached one
    /// (another background, or its first markers differ from the cached markers).
    #[error("the scene does not extend the cached one: same background and the cached markers first are required")]
    CacheMismatch,
    /// The supersampling factor is outside `1..=max`.
    #[error(
        "supersampling = {supersampling} must be between 1 and {max} (sub-samples per pixel side)"
    )]
    BadSupersampling {
        /// The factor given.
        supersampling: u32,
        /// The largest accepted factor.
        max: u32,
    },
    /// The ray map would hold more sub-samples than the renderer accepts (memory bound).
    #[error("{width}x{height} at supersampling {supersampling} needs {samples} ray samples, more than the limit of {max_samples}; lower the supersampling")]
    TooManySamples {
        /// Image width, pixels.
        width: u32,
        /// Image height, pixels.
        height: u32,
        /// Sub-samples per pixel side.
        supersampling: u32,
        /// Sub-samples needed.
        samples: u64,
        /// The limit.
        max_samples: u64,
    },
    /// A marker's border is zero cells wide: it could not be detected.
    #[error("marker {id}: border_bits = 0; the black border must be at least one cell wide")]
    BorderTooThin {
        /// Marker id.
        id: usize,
    },
    /// The robot's marker with its white quiet zone is larger than the top of its body.
    #[error("the robot's marker with its quiet zone is {drawn_m} m wide, more than the body's top ({top_m} m)")]
    MarkerDoesNotFit {
        /// Side of the marker's drawn area (black square plus quiet zone), metres.
        drawn_m: f64,
        /// The smaller side of the body's top, metres.
        top_m: f64,
    },
    /// A procedural texture asks for more shapes or grid cells than the renderer accepts.
    #[error("texture {name} = {value} exceeds the limit of {max}")]
    TextureTooLarge {
        /// Which quantity.
        name: &'static str,
        /// The value requested.
        value: u64,
        /// The limit.
        max: u64,
    },
}

/// Checks that `value` is finite and strictly positive.
pub(crate) fn positive(name: &'static str, value: f64) -> Result<(), SimError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(SimError::BadParameter {
            name,
            value,
            requirement: "finite and positive",
        })
    }
}

/// Checks that `value` is finite and at least 0.
pub(crate) fn non_negative(name: &'static str, value: f64) -> Result<(), SimError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(SimError::BadParameter {
            name,
            value,
            requirement: "finite and at least 0",
        })
    }
}

/// Checks that `value` is a reflectance in `[0, 1]`.
pub(crate) fn reflectance(name: &'static str, value: f64) -> Result<(), SimError> {
    if (0.0..=1.0).contains(&value) {
        Ok(())
    } else {
        Err(SimError::BadParameter {
            name,
            value,
            requirement: "a reflectance in [0, 1]",
        })
    }
}
