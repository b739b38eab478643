//! Board description files: what `overcam board --describe` writes and `overcam charuco
//! --board` reads (JSON, or the same fields in YAML), so the board used to print is the board
//! used to detect.
//!
//! ```json
//! {"kind": "charuco", "squares": [7, 5], "square_length": 0.04, "marker_length": 0.03,
//!  "dictionary": "DICT_5X5_100", "legacy": false, "first_id": 0}
//! {"kind": "grid", "markers": [4, 3], "marker_length": 0.05, "separation": 0.01,
//!  "dictionary": "DICT_4X4_50", "first_id": 0}
//! ```
//! Lengths are metres; `dictionary` is a predefined name or a dictionary file.

use super::board::{BoardError, CharucoBoard, GridBoard};
use super::dictionary::Dictionary;
use super::error::DictionaryError;
use nalgebra::Point3;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Largest board file read, bytes: a description is a few hundred bytes.
pub const MAX_BOARD_FILE_BYTES: u64 = 64 * 1024;

/// A board as its file describes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum BoardSpec {
    /// A ChArUco board.
    Charuco {
        /// Squares across and down.
        squares: [u32; 2],
        /// Side of a square, metres.
        square_length: f64,
        /// Side of a marker, metres.
        marker_length: f64,
        /// Predefined dictionary name or dictionary file.
        dictionary: String,
        /// OpenCV's legacy layout.
        #[serde(default)]
        legacy: bool,
        /// Id of the first marker.
        #[serde(default)]
        first_id: u32,
    },
    /// A grid of markers.
    Grid {
        /// Markers across and down.
        markers: [u32; 2],
        /// Side of a marker, metres.
        marker_length: f64,
        /// Gap between markers, metres.
        separation: f64,
        /// Predefined dictionary name or dictionary file.
        dictionary: String,
        /// Id of the first marker.
        #[serde(default)]
        first_id: u32,
    },
}

/// A board built from its description.
#[derive(Debug, Clone, PartialEq)]
pub enum Board {
    /// A ChArUco board.
    Charuco(CharucoBoard),
    /// A grid of markers.
    Grid(GridBoard),
}

/// Why a board file cannot be used.
#[derive(Debug, Error)]
pub enum BoardFileError {
    /// The file cannot be read.
    #[error("cannot read board file {path}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The file is larger than [`MAX_BOARD_FILE_BYTES`].
    #[error("{path}: {bytes} bytes is not a board description (at most {limit})")]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// Its size.
        bytes: u64,
        /// The limit.
        limit: u64,
    },
    /// The file is not a board description.
    #[error("{path}: not a board description: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The dictionary it names cannot be loaded.
    #[error("{path}: {source}")]
    Dictionary {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: DictionaryError,
    },
    /// The board it describes is not valid.
    #[error("{path}: {source}")]
    Board {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: BoardError,
    },
}

impl BoardSpec {
    /// Reads a description (JSON or YAML).
    pub fn load(path: &Path) -> Result<Self, BoardFileError> {
        let io = |source| BoardFileError::Io {
            path: path.to_path_buf(),
            source,
        };
        let bytes = std::fs::metadata(path).map_err(io)?.len();
        if bytes > MAX_BOARD_FILE_BYTES {
            return Err(BoardFileError::TooLarge {
                path: path.to_path_buf(),
                bytes,
                limit: MAX_BOARD_FILE_BYTES,
            });
        }
        let text = std::fs::read_to_string(path).map_err(io)?;
        Self::parse(&text).map_err(|message| BoardFileError::Parse {
            path: path.to_path_buf(),
            message,
        })
    }

    /// Parses a description (JSON, or YAML with the same fields).
    pub fn parse(text: &str) -> Result<Self, String> {
        match serde_json::from_str(text) {
            Ok(spec) => Ok(spec),
            Err(json) if text.trim_start().starts_with('{') => Err(json.to_string()),
            Err(_) => serde_saphyr::from_str(text).map_err(|e| e.to_string()),
        }
    }

    /// The description as one line of JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_default() + "\n"
    }

    /// Builds the board (loading a predefined dictionary or a dictionary file).
    pub fn build(&self) -> Result<Board, BoardFileError> {
        self.build_named(Path::new("the board"))
    }

    /// [`BoardSpec::build`], naming `path` in its errors.
    pub fn build_named(&self, path: &Path) -> Result<Board, BoardFileError> {
        let dict = |name: &str| {
            Dictionary::load(name).map_err(|source| BoardFileError::Dictionary {
                path: path.to_path_buf(),
                source,
            })
        };
        let board = |source| BoardFileError::Board {
            path: path.to_path_buf(),
            source,
        };
        Ok(match self {
            BoardSpec::Charuco {
                squares,
                square_length,
                marker_length,
                dictionary,
                legacy,
                first_id,
            } => Board::Charuco(
                CharucoBoard::new(
                    (squares[0], squares[1]),
                    *square_length,
                    *marker_length,
                    dict(dictionary)?,
                )
                .and_then(|b| b.with_first_id(*first_id))
                .map_err(board)?
                .legacy(*legacy),
            ),
            BoardSpec::Grid {
                markers,
                marker_length,
                separation,
                dictionary,
                first_id,
            } => Board::Grid(
                GridBoard::new(
                    (markers[0], markers[1]),
                    *marker_length,
                    *separation,
                    dict(dictionary)?,
                )
                .and_then(|b| b.with_first_id(*first_id))
                .map_err(board)?,
            ),
        })
    }
}

impl Board {
    /// The dictionary of the board's markers.
    pub fn dictionary(&self) -> &Dictionary {
        match self {
            Board::Charuco(b) => b.dictionary(),
            Board::Grid(b) => b.dictionary(),
        }
    }

    /// The board's marker ids, in OpenCV's marker order.
    pub fn ids(&self) -> &[u32] {
        match self {
            Board::Charuco(b) => b.ids(),
            Board::Grid(b) => b.ids(),
        }
    }

    /// Side of a marker, metres.
    pub fn marker_length(&self) -> f64 {
        match self {
            Board::Charuco(b) => b.marker_length(),
            Board::Grid(b) => b.marker_length(),
        }
    }

    /// Corners of the marker at `index` (OpenCV's board frame: metres, x along the columns, y
    /// down the rows of the print, z into it; clockwise from the top-left as printed).
    pub fn marker_object_corners(&self, index: usize) -> Option<[Point3<f64>; 4]> {
        match self {
            Board::Charuco(b) => b.marker_object_corners(index),
            Board::Grid(b) => b.marker_object_corners(index),
        }
    }

    /// Width and height of the printed pattern (without the quiet zone), metres: the squares
    /// of a ChArUco board, the outer marker edges of a grid.
    pub fn extent_m(&self) -> (f64, f64) {
        match self {
            Board::Charuco(b) => {
                let (x, y) = b.squares();
                let s = b.square_length();
                (f64::from(x) * s, f64::from(y) * s)
            }
            Board::Grid(b) => {
                let (x, y) = b.markers();
                let (m, g) = (b.marker_length(), b.separation());
                let span = |n: u32| f64::from(n) * m + f64::from(n.saturating_sub(1)) * g;
                (span(x), span(y))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_and_yaml_describe_the_same_board() {
        let json = r#"{"kind": "charuco", "squares": [7, 5], "square_length": 0.04,
            "marker_length": 0.03, "dictionary": "DICT_5X5_100", "legacy": true}"#;
        let yaml = "kind: charuco\nsquares: [7, 5]\nsquare_length: 0.04\nmarker_length: 0.03\n\
                    dictionary: DICT_5X5_100\nlegacy: true\n";
        let a = BoardSpec::parse(json).unwrap();
        assert_eq!(a, BoardSpec::parse(yaml).unwrap());
        assert_eq!(BoardSpec::parse(&a.to_json()).unwrap(), a);
        let Board::Charuco(b) = a.build().unwrap() else {
            panic!("not a ChArUco board");
        };
        assert_eq!(b.squares(), (7, 5));
        assert!(b.is_legacy());
    }

    #[test]
    fn bad_descriptions_say_what_is_wrong() {
        let e = BoardSpec::parse(r#"{"kind": "charuco", "squares": [7, 5]}"#).unwrap_err();
        assert!(e.contains("square_length"), "{e}");
        let e = BoardSpec::parse(r#"{"kind": "hexagon"}"#).unwrap_err();
        assert!(e.contains("hexagon"), "{e}");
        let spec = BoardSpec::Grid {
            markers: [2, 2],
            marker_length: 0.05,
            separation: 0.01,
            dictionary: "DICT_9X9_1".into(),
            first_id: 0,
        };
        assert!(matches!(
            spec.build(),
            Err(BoardFileError::Dictionary { .. })
        ));
        let spec = BoardSpec::Charuco {
            squares: [5, 5],
            square_length: 0.03,
            marker_length: 0.04,
            dictionary: "DICT_4X4_50".into(),
            legacy: false,
            first_id: 0,
        };
        let e = spec.build().unwrap_err().to_string();
        assert!(e.contains("smaller than the square"), "{e}");
    }
}
