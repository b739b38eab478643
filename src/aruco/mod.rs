//! ArUco markers: dictionaries, identification and printable marker images.

mod error;

pub use error::DictionaryError;
