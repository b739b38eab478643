//! The extension module `overcam._overcam` of the `overcam` wheel. The Python package around it
//! (python/overcam) re-exports these names: `overcam.Error` and, in `overcam.aruco`, a subset
//! of `cv2.aruco` with cv2's names, argument order, shapes and dtypes, so that a script can swap
//! one module for the other.
//!
//! Every call into the library runs with the GIL released and inside `catch_unwind`: a Rust
//! panic (a bug) reaches Python as `overcam.InternalError`, never as an abort.

mod aruco;
mod image_in;

use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;

create_exception!(
    overcam,
    Error,
    PyException,
    "An error from overcam: bad input (named in the message) or an internal failure."
);
create_exception!(
    overcam,
    ImageError,
    Error,
    "An image argument that is not a usable image: not a numpy array, not uint8, a shape \
     that is not HxW, HxWx1, HxWx3 or HxWx4, or no pixels."
);
create_exception!(
    overcam,
    ParameterError,
    Error,
    "A parameter out of its range (the message names it and the valid values)."
);
create_exception!(
    overcam,
    FileError,
    Error,
    "A file that cannot be read or is not in the expected format."
);
create_exception!(
    overcam,
    InternalError,
    Error,
    "A bug in overcam (a Rust panic, caught before it reached Python): please report it."
);

/// `e` and its sources, as the command line prints them ("cannot read dictionary file x.yml:
/// No such file or directory").
pub(crate) fn message(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        let s_text = s.to_string();
        if !text.ends_with(&s_text) {
            text.push_str(": ");
            text.push_str(&s_text);
        }
        source = s.source();
    }
    text
}

/// Runs `f` and turns a panic into `overcam.InternalError` naming `what`.
pub(crate) fn no_panic<T>(what: &str, f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(payload) => {
            let msg = payload
                .downcast_ref::<&str>()
                .map(|s| (*s).to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            Err(InternalError::new_err(format!(
                "internal error in overcam's {what} (a bug, please report it): {msg}"
            )))
        }
    }
}

/// Test hook: panics inside [`no_panic`], so the tests can check that a panic becomes
/// `overcam.Error` and the interpreter survives.
#[pyfunction]
fn _panic_for_test(py: Python<'_>) -> PyResult<()> {
    py.detach(|| no_panic("panic test", || panic!("deliberate panic for the test")))
}

#[pymodule]
fn _overcam(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    let py = m.py();
    m.add("Error", py.get_type::<Error>())?;
    m.add("ImageError", py.get_type::<ImageError>())?;
    m.add("ParameterError", py.get_type::<ParameterError>())?;
    m.add("FileError", py.get_type::<FileError>())?;
    m.add("InternalError", py.get_type::<InternalError>())?;
    m.add_function(wrap_pyfunction!(_panic_for_test, m)?)?;
    aruco::register(m)?;
    Ok(())
}
