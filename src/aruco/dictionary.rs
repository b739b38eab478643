//! ArUco and AprilTag dictionaries: OpenCV's predefined tables compiled in, custom dictionaries
//! read from OpenCV's dictionary YAML, and marker identification with OpenCV's exact rules.
//!
//! **Bit order.** A marker of `n` cells per side is one `u64` holding its `n²` cells row-major
//! (row 0 left to right, then row 1, ...); the first cell is the most significant of the `n²`
//! low bits, and 1 means a white cell. This is the order of OpenCV's `getByteListFromBits`
//! (which then splits it into bytes, the last one right-aligned when `n²` is not a multiple of 8).
//!
//! **Rotations.** Like OpenCV's `bytesList`, every marker is kept in 4 rotations: rotation `k` is
//! the rotation-0 marker turned `k`×90° counter-clockwise, i.e. for rotation 1
//! `new(r, c) = old(c, n−1−r)`. [`Dictionary::identify`] reports the stored rotation that matched
//! the observed bits, as OpenCV does.
//!
//! The predefined tables are `dictionaries/*.txt`, dumped from opencv-contrib-python 4.14.0 by
//! `dictionaries/generate.py` (rotation 0 only; the others are derived here and checked against
//! OpenCV in `tests/opencv_dictionary.rs`).

use super::error::DictionaryError;
use std::fmt;
use std::path::Path;
use std::sync::OnceLock;

/// Smallest marker size overcam accepts, cells per side.
pub const MIN_MARKER_SIZE: usize = 2;
/// Largest marker size overcam accepts, cells per side (8×8 = 64 bits fill a `u64`).
pub const MAX_MARKER_SIZE: usize = 8;

/// One predefined dictionary: overcam's name, OpenCV's constant, the committed table.
struct Builtin {
    name: &'static str,
    opencv_name: &'static str,
    table: &'static str,
}

macro_rules! builtin {
    ($name:literal, $opencv:literal) => {
        Builtin {
            name: $name,
            opencv_name: $opencv,
            table: include_str!(concat!("../../dictionaries/", $name, ".txt")),
        }
    };
}

/// In OpenCV's enum order (`DICT_4X4_50` = 0 … `DICT_ARUCO_MIP_36h12` = 21).
const BUILTINS: [Builtin; 22] = [
    builtin!("4x4_50", "DICT_4X4_50"),
    builtin!("4x4_100", "DICT_4X4_100"),
    builtin!("4x4_250", "DICT_4X4_250"),
    builtin!("4x4_1000", "DICT_4X4_1000"),
    builtin!("5x5_50", "DICT_5X5_50"),
    builtin!("5x5_100", "DICT_5X5_100"),
    builtin!("5x5_250", "DICT_5X5_250"),
    builtin!("5x5_1000", "DICT_5X5_1000"),
    builtin!("6x6_50", "DICT_6X6_50"),
    builtin!("6x6_100", "DICT_6X6_100"),
    builtin!("6x6_250", "DICT_6X6_250"),
    builtin!("6x6_1000", "DICT_6X6_1000"),
    builtin!("7x7_50", "DICT_7X7_50"),
    builtin!("7x7_100", "DICT_7X7_100"),
    builtin!("7x7_250", "DICT_7X7_250"),
    builtin!("7x7_1000", "DICT_7X7_1000"),
    builtin!("aruco_original", "DICT_ARUCO_ORIGINAL"),
    builtin!("apriltag_16h5", "DICT_APRILTAG_16h5"),
    builtin!("apriltag_25h9", "DICT_APRILTAG_25h9"),
    builtin!("apriltag_36h10", "DICT_APRILTAG_36h10"),
    builtin!("apriltag_36h11", "DICT_APRILTAG_36h11"),
    builtin!("aruco_mip_36h12", "DICT_ARUCO_MIP_36h12"),
];

/// Each table is parsed on first use only.
static PARSED: [OnceLock<Result<Dictionary, String>>; 22] = [const { OnceLock::new() }; 22];

/// A set of square binary markers with their 4 rotations and OpenCV's error-correction budget.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Dictionary {
    name: String,
    label: String,
    marker_size: usize,
    max_correction_bits: u32,
    /// Per marker id, the cells of rotations 0..4 (see the module doc for the bit order).
    codes: Vec<[u64; 4]>,
}

/// A square grid of marker cells (white = `true`), packed like a dictionary code.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct MarkerBits {
    size: usize,
    cells: u64,
}

/// The answer of [`Dictionary::identify`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Identified {
    /// Marker id (row of the dictionary).
    pub id: usize,
    /// Stored rotation (0..4, counter-clockwise quarter turns) that matched the observed bits.
    pub rotation: u8,
    /// Number of cells that differ from that rotation.
    pub hamming: u32,
}

fn check_size(marker_size: usize) -> Result<(), DictionaryError> {
    if (MIN_MARKER_SIZE..=MAX_MARKER_SIZE).contains(&marker_size) {
        Ok(())
    } else {
        Err(DictionaryError::MarkerSizeOutOfRange {
            marker_size,
            min: MIN_MARKER_SIZE,
            max: MAX_MARKER_SIZE,
        })
    }
}

fn mask(marker_size: usize) -> u64 {
    let bits = marker_size * marker_size;
    if bits >= 64 {
        u64::MAX
    } else {
        (1u64 << bits) - 1
    }
}

/// Bit of cell (row, col) in a code of `n` cells per side.
#[inline]
fn bit(n: usize, row: usize, col: usize) -> u64 {
    1u64 << (n * n - 1 - (row * n + col))
}

/// The code turned 90° counter-clockwise: `new(r, c) = old(c, n−1−r)`.
fn rotate_ccw(code: u64, n: usize) -> u64 {
    let mut out = 0;
    for r in 0..n {
        for c in 0..n {
            if code & bit(n, c, n - 1 - r) != 0 {
                out |= bit(n, r, c);
            }
        }
    }
    out
}

/// OpenCV's `int(double)` on x86: truncation, and `INT_MIN` for NaN or out-of-range values.
fn opencv_int(value: f64) -> i64 {
    if value.is_nan() || value <= -2_147_483_649.0 || value >= 2_147_483_648.0 {
        i64::from(i32::MIN)
    } else {
        value.trunc() as i64
    }
}

impl MarkerBits {
    /// Wraps packed cells (module doc bit order); bits above `size²` are dropped.
    pub fn new(size: usize, cells: u64) -> Result<Self, DictionaryError> {
        check_size(size)?;
        Ok(Self {
            size,
            cells: cells & mask(size),
        })
    }

    /// Builds the grid from `white(row, col)`.
    pub fn from_fn(
        size: usize,
        mut white: impl FnMut(usize, usize) -> bool,
    ) -> Result<Self, DictionaryError> {
        check_size(size)?;
        let mut cells = 0;
        for r in 0..size {
            for c in 0..size {
                if white(r, c) {
                    cells |= bit(size, r, c);
                }
            }
        }
        Ok(Self { size, cells })
    }

    /// Builds the grid from rows of cells (white = `true`); the rows must form a square.
    pub fn from_rows<R: AsRef<[bool]>>(rows: &[R]) -> Result<Self, DictionaryError> {
        let n = rows.len();
        for (row, cells) in rows.iter().enumerate() {
            if cells.as_ref().len() != n {
                return Err(DictionaryError::NotSquare {
                    row,
                    found: cells.as_ref().len(),
                    expected: n,
                });
            }
        }
        Self::from_fn(n, |r, c| rows[r].as_ref()[c])
    }

    /// Cells per side.
    pub fn size(&self) -> usize {
        self.size
    }

    /// The packed cells (module doc bit order).
    pub fn cells(&self) -> u64 {
        self.cells
    }

    /// True when cell (row, col) is white; cells outside the grid read as black (`false`).
    pub fn get(&self, row: usize, col: usize) -> bool {
        row < self.size && col < self.size && self.cells & bit(self.size, row, col) != 0
    }

    /// Sets cell (row, col); cells outside the grid are ignored.
    pub fn set(&mut self, row: usize, col: usize, white: bool) {
        if row < self.size && col < self.size {
            let b = bit(self.size, row, col);
            if white {
                self.cells |= b;
            } else {
                self.cells &= !b;
            }
        }
    }

    /// The grid turned `quarter_turns`×90° counter-clockwise (OpenCV's rotation direction).
    pub fn rotated_ccw(&self, quarter_turns: u8) -> Self {
        let mut cells = self.cells;
        for _ in 0..quarter_turns % 4 {
            cells = rotate_ccw(cells, self.size);
        }
        Self {
            size: self.size,
            cells,
        }
    }

    /// The cells as rows, white = `true`.
    pub fn rows(&self) -> Vec<Vec<bool>> {
        (0..self.size)
            .map(|r| (0..self.size).map(|c| self.get(r, c)).collect())
            .collect()
    }
}

/// ASCII art, one line per row: `#` black, `.` white.
impl fmt::Display for MarkerBits {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for r in 0..self.size {
            let line: String = (0..self.size)
                .map(|c| if self.get(r, c) { '.' } else { '#' })
                .collect();
            writeln!(f, "{line}")?;
        }
        Ok(())
    }
}

/// The largest dictionary file read, bytes (OpenCV's largest, 1000 markers of 7x7, is about
/// 60 kB as YAML).
pub const MAX_DICTIONARY_FILE_BYTES: u64 = 16 << 20;

impl Dictionary {
    /// A dictionary from rotation-0 codes (module doc bit order; bits above `marker_size²` are
    /// dropped). `label` is the name printed on markers.
    pub fn new(
        name: impl Into<String>,
        label: impl Into<String>,
        marker_size: usize,
        max_correction_bits: u32,
        rotation0: &[u64],
    ) -> Result<Self, DictionaryError> {
        let name = name.into();
        check_size(marker_size)?;
        if rotation0.is_empty() {
            return Err(DictionaryError::NoMarkers { name });
        }
        let m = mask(marker_size);
        let codes = rotation0
            .iter()
            .map(|&code| {
                let r0 = code & m;
                let r1 = rotate_ccw(r0, marker_size);
                let r2 = rotate_ccw(r1, marker_size);
                let r3 = rotate_ccw(r2, marker_size);
                [r0, r1, r2, r3]
            })
            .collect();
        Ok(Self {
            name,
            label: label.into(),
            marker_size,
            max_correction_bits,
            codes,
        })
    }

    /// A predefined dictionary by name: overcam's (`4x4_50`, `apriltag_36h11`) or OpenCV's
    /// (`DICT_4X4_50`), case-insensitive. Parsed once, then shared.
    pub fn predefined(name: &str) -> Result<&'static Dictionary, DictionaryError> {
        let lower = name.trim().to_ascii_lowercase();
        let short = lower.strip_prefix("dict_").unwrap_or(&lower);
        let Some(index) = BUILTINS.iter().position(|b| b.name == short) else {
            return Err(DictionaryError::UnknownName {
                name: name.to_string(),
                valid: Self::predefined_names().join(", "),
            });
        };
        let builtin = &BUILTINS[index];
        PARSED[index]
            .get_or_init(|| parse_table(builtin).map_err(|e| e.to_string()))
            .as_ref()
            .map_err(|reason| DictionaryError::CorruptBuiltin {
                name: builtin.name.to_string(),
                reason: reason.clone(),
            })
    }

    /// overcam's names of the predefined dictionaries, in OpenCV's enum order.
    pub fn predefined_names() -> Vec<&'static str> {
        BUILTINS.iter().map(|b| b.name).collect()
    }

    /// A predefined name, or a path to OpenCV dictionary YAML (at most
    /// [`MAX_DICTIONARY_FILE_BYTES`]). It is a path when it exists,
    /// contains `/`, or ends in `.yml`/`.yaml`.
    pub fn load(name_or_path: &str) -> Result<Dictionary, DictionaryError> {
        let lower = name_or_path.to_ascii_lowercase();
        let path = Path::new(name_or_path);
        if path.exists()
            || name_or_path.contains('/')
            || lower.ends_with(".yml")
            || lower.ends_with(".yaml")
        {
            Self::load_file(path)
        } else {
            Self::predefined(name_or_path).cloned()
        }
    }

    /// A dictionary YAML file (at most [`MAX_DICTIONARY_FILE_BYTES`]), by path: also for a
    /// name that is not UTF-8, which [`Dictionary::load`] cannot take.
    ///
    /// # Errors
    /// [`DictionaryError::Io`] when the file cannot be read or is too large, else as
    /// [`Dictionary::from_opencv_yaml`].
    pub fn load_file(path: &Path) -> Result<Dictionary, DictionaryError> {
        let io = |source| DictionaryError::Io {
            path: path.to_path_buf(),
            source,
        };
        use crate::bounded_read::{read_text, BoundedReadError};
        let text = read_text(path, MAX_DICTIONARY_FILE_BYTES).map_err(|e| match e {
            BoundedReadError::Io(e) => io(e),
            BoundedReadError::TooLarge { .. } => io(std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!(
                    "more than the {MAX_DICTIONARY_FILE_BYTES}-byte limit for a dictionary file"
                ),
            )),
        })?;
        Self::from_opencv_yaml(&text, path)
    }

    /// Reads a custom dictionary in the YAML that OpenCV's `Dictionary::writeDictionary` writes
    /// (`nmarkers`, `markersize`, optional `maxCorrectionBits`, `marker_<i>` strings of `0`/`1`,
    /// row-major, 1 = white). A missing `maxCorrectionBits` is 0, OpenCV's default in
    /// `readDictionary`. `path` only names the file in errors and gives the dictionary its name.
    ///
    /// The text is read as YAML (serde-saphyr; OpenCV's `%YAML:1.0` header accepted), and the
    /// fields of a nested map as if they stood at the top (so a dictionary nested under one
    /// name also reads). Numbers may be quoted; bit strings should be, as OpenCV writes them,
    /// since YAML reads an unquoted `0110` as the number 110.
    pub fn from_opencv_yaml(text: &str, path: &Path) -> Result<Dictionary, DictionaryError> {
        use crate::camera::YamlNode as Node;
        let fields =
            crate::camera::flat_fields(text).map_err(|message| DictionaryError::Parse {
                path: path.to_path_buf(),
                message,
            })?;
        let get = |field: &str| {
            fields
                .iter()
                .rev()
                .find(|f| f.key == field && f.value != Node::Null)
                .map(|f| &f.value)
        };
        let number = |field: &str| -> Result<Option<usize>, DictionaryError> {
            let bad = |value: String| DictionaryError::BadNumber {
                path: path.to_path_buf(),
                field: field.to_string(),
                value,
            };
            match get(field) {
                None => Ok(None),
                Some(Node::Int(i)) => usize::try_from(*i)
                    .map(Some)
                    .map_err(|_| bad(i.to_string())),
                Some(Node::Str(s)) => s
                    .trim()
                    .parse::<usize>()
                    .map(Some)
                    .map_err(|_| bad(s.clone())),
                Some(Node::Float(f)) => Err(bad(format!("{f:?}"))),
                Some(Node::Bool(b)) => Err(bad(b.to_string())),
                Some(other) => Err(bad(other.describe())),
            }
        };
        let missing = |field: &str| DictionaryError::MissingField {
            path: path.to_path_buf(),
            field: field.to_string(),
        };
        let nmarkers = number("nmarkers")?.ok_or_else(|| missing("nmarkers"))?;
        let marker_size = number("markersize")?.ok_or_else(|| missing("markersize"))?;
        let max_correction_bits = number("maxCorrectionBits")?.unwrap_or(0);
        let max_correction_bits =
            u32::try_from(max_correction_bits).map_err(|_| DictionaryError::BadNumber {
                path: path.to_path_buf(),
                field: "maxCorrectionBits".to_string(),
                value: max_correction_bits.to_string(),
            })?;
        let in_file = |reason: DictionaryError| DictionaryError::InFile {
            path: path.to_path_buf(),
            reason: Box::new(reason),
        };
        check_size(marker_size).map_err(in_file)?;
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| path.display().to_string());
        if nmarkers == 0 {
            return Err(in_file(DictionaryError::NoMarkers { name }));
        }
        let mut distinct: Vec<&str> = fields
            .iter()
            .filter(|f| f.value != Node::Null)
            .map(|f| f.key.as_str())
            .filter(|k| {
                k.strip_prefix("marker_")
                    .is_some_and(|d| !d.is_empty() && d.bytes().all(|b| b.is_ascii_digit()))
            })
            .collect();
        distinct.sort_unstable();
        distinct.dedup();
        let expected = marker_size * marker_size;
        // nmarkers comes from the file: reserve no more than the marker fields present.
        let mut codes = Vec::with_capacity(nmarkers.min(distinct.len()));
        for id in 0..nmarkers {
            let field = format!("marker_{id}");
            let value = match get(&field).ok_or_else(|| missing(&field))? {
                Node::Str(s) => s.clone(),
                // An unquoted bit string is a number to YAML: its digits are the bits unless
                // it started with a 0 (then its length tells).
                Node::Int(i) if *i >= 0 => i.to_string(),
                other => {
                    return Err(DictionaryError::BitStringNotText {
                        path: path.to_path_buf(),
                        field,
                        found: other.describe(),
                    })
                }
            };
            let found = value.chars().count();
            if found != expected {
                return Err(DictionaryError::BitStringLength {
                    path: path.to_path_buf(),
                    field,
                    marker_size,
                    expected,
                    found,
                });
            }
            let mut code = 0u64;
            for ch in value.chars() {
                code = (code << 1)
                    | match ch {
                        '0' => 0,
                        '1' => 1,
                        character => {
                            return Err(DictionaryError::BitStringChar {
                                path: path.to_path_buf(),
                                field,
                                character,
                            })
                        }
                    };
            }
            codes.push(code);
        }
        if distinct.len() != nmarkers {
            return Err(DictionaryError::MarkerCountMismatch {
                path: path.to_path_buf(),
                nmarkers,
                found: distinct.len(),
            });
        }
        let label = path
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| name.clone());
        Self::new(name, label, marker_size, max_correction_bits, &codes).map_err(in_file)
    }

    /// overcam's name (`4x4_50`; the file stem for a custom dictionary).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The name printed on markers: OpenCV's constant (`DICT_4X4_50`) or the custom file's name.
    pub fn label(&self) -> &str {
        &self.label
    }

    /// Cells per side of the marker's data area (without the black border).
    pub fn marker_size(&self) -> usize {
        self.marker_size
    }

    /// OpenCV's `maxCorrectionBits`: bits identification may correct at rate 1.
    pub fn max_correction_bits(&self) -> u32 {
        self.max_correction_bits
    }

    /// Number of markers (ids are `0..len()`).
    pub fn len(&self) -> usize {
        self.codes.len()
    }

    /// Never true: a dictionary is built with at least one marker.
    pub fn is_empty(&self) -> bool {
        self.codes.is_empty()
    }

    /// The 4 rotations of every marker, indexed `[id][rotation]` (module doc bit order).
    pub fn codes(&self) -> &[[u64; 4]] {
        &self.codes
    }

    fn check_id(&self, id: usize) -> Result<(), DictionaryError> {
        if id < self.codes.len() {
            Ok(())
        } else {
            Err(DictionaryError::IdOutOfRange {
                id,
                dictionary: self.label.clone(),
                count: self.codes.len(),
                last: self.codes.len() - 1,
            })
        }
    }

    /// The cells of marker `id` at rotation 0.
    pub fn bits(&self, id: usize) -> Result<MarkerBits, DictionaryError> {
        self.check_id(id)?;
        Ok(MarkerBits {
            size: self.marker_size,
            cells: self.codes[id][0],
        })
    }

    /// OpenCV's `Dictionary::identify`: with `T = int(max_correction_bits · rate)`, the **first**
    /// id whose smallest Hamming distance over the 4 rotations is ≤ `T`, and the first rotation
    /// reaching that distance. Bits of another size than the dictionary's never match. A NaN or
    /// huge rate identifies nothing (OpenCV's `int()` gives `INT_MIN` there on x86).
    pub fn identify(&self, bits: &MarkerBits, error_correction_rate: f64) -> Option<Identified> {
        if bits.size != self.marker_size {
            return None;
        }
        self.identify_cells(bits.cells, error_correction_rate)
    }

    /// [`Dictionary::identify`] on packed cells (module doc bit order), for the detector's loop.
    pub fn identify_cells(&self, cells: u64, error_correction_rate: f64) -> Option<Identified> {
        let threshold = opencv_int(f64::from(self.max_correction_bits) * error_correction_rate);
        if threshold < 0 {
            return None;
        }
        let cells = cells & mask(self.marker_size);
        let threshold = threshold.min(64) as u32;
        self.codes.iter().enumerate().find_map(|(id, rotations)| {
            let (rotation, hamming) = min_distance(cells, rotations);
            (hamming <= threshold).then_some(Identified {
                id,
                rotation,
                hamming,
            })
        })
    }

    /// OpenCV 4.14's `identify` on cell white ratios (`n²` values, row-major): a cell is an
    /// error against a black code cell when its ratio is > `valid_bit_id_threshold` and against a
    /// white one when it is < `1 − valid_bit_id_threshold` (`f32`, as OpenCV), so a ratio in
    /// between mismatches both. Then the first id whose best rotation has at most
    /// `int(max_correction_bits · rate)` errors, as [`Dictionary::identify`]. `None` when the
    /// slice does not hold `marker_size²` ratios.
    pub fn identify_ratios(
        &self,
        ratios: &[f32],
        error_correction_rate: f64,
        valid_bit_id_threshold: f32,
    ) -> Option<Identified> {
        let n = self.marker_size;
        if ratios.len() != n * n {
            return None;
        }
        let inv = 1.0f32 - valid_bit_id_threshold;
        let (mut not_black, mut not_white) = (0u64, 0u64);
        for &r in ratios {
            not_black = (not_black << 1) | u64::from(r > valid_bit_id_threshold);
            not_white = (not_white << 1) | u64::from(r < inv);
        }
        self.identify_masks(not_black, not_white, error_correction_rate)
    }

    /// The search of [`Dictionary::identify_ratios`] on packed masks (module doc bit order):
    /// `not_black` marks cells that are errors against a black code cell, `not_white` against a
    /// white one. The distance to a code `c` is `popcount(not_black & !c | not_white & c)`.
    pub fn identify_masks(
        &self,
        not_black: u64,
        not_white: u64,
        error_correction_rate: f64,
    ) -> Option<Identified> {
        let threshold = opencv_int(f64::from(self.max_correction_bits) * error_correction_rate);
        if threshold < 0 {
            return None;
        }
        let m = mask(self.marker_size);
        let (not_black, not_white) = (not_black & m, not_white & m);
        let threshold = threshold.min(64) as u32;
        self.codes.iter().enumerate().find_map(|(id, rotations)| {
            let mut best = (0u8, u32::MAX);
            for (r, &code) in rotations.iter().enumerate() {
                let d = ((not_black & !code) | (not_white & code)).count_ones();
                if d < best.1 {
                    best = (r as u8, d);
                    if d == 0 {
                        break;
                    }
                }
            }
            (best.1 <= threshold).then_some(Identified {
                id,
                rotation: best.0,
                hamming: best.1,
            })
        })
    }

    /// OpenCV's `getDistanceToId`: the smallest Hamming distance between `bits` and marker `id`,
    /// over the 4 rotations or rotation 0 only.
    pub fn distance_to_id(
        &self,
        bits: &MarkerBits,
        id: usize,
        all_rotations: bool,
    ) -> Result<u32, DictionaryError> {
        self.check_id(id)?;
        if bits.size != self.marker_size {
            return Err(DictionaryError::SizeMismatch {
                dictionary: self.label.clone(),
                expected: self.marker_size,
                found: bits.size,
            });
        }
        let rotations = &self.codes[id];
        Ok(if all_rotations {
            min_distance(bits.cells, rotations).1
        } else {
            (bits.cells ^ rotations[0]).count_ones()
        })
    }
}

/// (first rotation reaching the minimum, minimum) of the Hamming distances, strict `<` as OpenCV.
#[inline]
fn min_distance(cells: u64, rotations: &[u64; 4]) -> (u8, u32) {
    let mut best = (0u8, (cells ^ rotations[0]).count_ones());
    for (r, &code) in rotations.iter().enumerate().skip(1) {
        let d = (cells ^ code).count_ones();
        if d < best.1 {
            best = (r as u8, d);
        }
    }
    best
}

/// Parses one committed table (format: `dictionaries/generate.py`).
fn parse_table(builtin: &Builtin) -> Result<Dictionary, String> {
    let mut lines = builtin
        .table
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'));
    let header: Vec<&str> = lines
        .next()
        .ok_or("no header line")?
        .split_whitespace()
        .collect();
    let field = |key: &str| -> Result<&str, String> {
        header
            .iter()
            .position(|w| *w == key)
            .and_then(|i| header.get(i + 1).copied())
            .ok_or_else(|| format!("header has no '{key}'"))
    };
    let number = |key: &str| -> Result<usize, String> {
        field(key)?
            .parse::<usize>()
            .map_err(|e| format!("header '{key}': {e}"))
    };
    if field("dictionary")? != builtin.name {
        return Err(format!("header names '{}'", field("dictionary")?));
    }
    let marker_size = number("marker_size")?;
    let max_correction_bits = u32::try_from(number("max_correction_bits")?)
        .map_err(|e| format!("max_correction_bits: {e}"))?;
    let count = number("markers")?;
    let codes = lines
        .map(|l| u64::from_str_radix(l, 16).map_err(|e| format!("row '{l}': {e}")))
        .collect::<Result<Vec<u64>, String>>()?;
    if codes.len() != count {
        return Err(format!("{} rows, header says {count}", codes.len()));
    }
    Dictionary::new(
        builtin.name,
        builtin.opencv_name,
        marker_size,
        max_correction_bits,
        &codes,
    )
    .map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_builtin_table_parses_with_its_header_count() {
        for name in Dictionary::predefined_names() {
            let d = Dictionary::predefined(name).unwrap();
            assert_eq!(d.name(), name);
            assert!(!d.is_empty());
            assert!(d
                .codes()
                .iter()
                .all(|r| r.iter().all(|&c| c & !mask(d.marker_size()) == 0)));
        }
    }

    #[test]
    fn names_are_accepted_in_opencv_and_overcam_spelling() {
        let a = Dictionary::predefined("DICT_4X4_50").unwrap();
        let b = Dictionary::predefined("4x4_50").unwrap();
        let c = Dictionary::predefined("dict_apriltag_36H11").unwrap();
        assert!(std::ptr::eq(a, b));
        assert_eq!(a.label(), "DICT_4X4_50");
        assert_eq!(c.label(), "DICT_APRILTAG_36h11");
    }

    #[test]
    fn unknown_name_lists_the_valid_names() {
        let err = Dictionary::predefined("4x4_51").unwrap_err().to_string();
        assert!(
            err.contains("4x4_51") && err.contains("apriltag_36h11"),
            "{err}"
        );
    }

    #[test]
    fn four_rotations_return_to_the_start() {
        let bits = Dictionary::predefined("5x5_100").unwrap().bits(17).unwrap();
        assert_eq!(bits.rotated_ccw(4), bits);
        assert_ne!(bits.rotated_ccw(1), bits);
    }

    #[test]
    fn exact_rotated_marker_is_identified_with_its_rotation() {
        let d = Dictionary::predefined("6x6_250").unwrap();
        for id in [0, 1, 100, 249] {
            for k in 0..4u8 {
                let seen = MarkerBits::new(6, d.codes()[id][k as usize]).unwrap();
                let found = d.identify(&seen, 0.6).unwrap();
                assert_eq!((found.id, found.rotation, found.hamming), (id, k, 0));
            }
        }
    }

    #[test]
    fn threshold_truncates_like_opencv_int() {
        // 6x6_250 corrects 5 bits at rate 1; int(5 * 0.39) = 1, int(5 * 0.4) = 2.
        let d = Dictionary::predefined("6x6_250").unwrap();
        let mut bits = d.bits(3).unwrap();
        bits.set(0, 0, !bits.get(0, 0));
        bits.set(5, 5, !bits.get(5, 5));
        assert_eq!(d.distance_to_id(&bits, 3, false).unwrap(), 2);
        assert!(d.identify(&bits, 0.39).is_none_or(|f| f.id != 3));
        assert_eq!(d.identify(&bits, 0.4).map(|f| f.id), Some(3));
        assert!(d.identify(&bits, f64::NAN).is_none());
    }

    #[test]
    fn yaml_reads_tutorial_like_text() {
        let text = "%YAML:1.0\nnmarkers: 2\nmarkersize: 2\nmarker_0: \"1000\"\nmarker_1: '0110'\n";
        let d = Dictionary::from_opencv_yaml(text, Path::new("x/small.yml")).unwrap();
        assert_eq!(
            (d.name(), d.len(), d.max_correction_bits()),
            ("small", 2, 0)
        );
        assert_eq!(d.codes()[0][0], 0b1000);
        assert_eq!(d.codes()[1][0], 0b0110);
    }

    #[test]
    fn yaml_reads_nested_unquoted_and_commented_fields() {
        let text = "%YAML:1.0\n---\ndict:\n  nmarkers: \"1\" # one\n  markersize: 2\n  \
                    marker_0: 1001\n";
        let d = Dictionary::from_opencv_yaml(text, Path::new("n.yml")).unwrap();
        assert_eq!((d.len(), d.codes()[0][0]), (1, 0b1001));
        let err = Dictionary::from_opencv_yaml(
            "nmarkers: 1\nmarkersize: 2\nmarker_0: [1]",
            Path::new("n.yml"),
        )
        .unwrap_err()
        .to_string();
        assert!(
            err.contains("marker_0") && err.contains("a list of 1 item"),
            "{err}"
        );
        let err = Dictionary::from_opencv_yaml("nmarkers: 1\nmarkersize: [2\n", Path::new("n.yml"))
            .unwrap_err()
            .to_string();
        assert!(err.starts_with("n.yml: not valid YAML at line"), "{err}");
    }

    #[test]
    fn yaml_errors_name_the_problem() {
        let p = Path::new("d.yml");
        let err = |t: &str| Dictionary::from_opencv_yaml(t, p).unwrap_err();
        assert!(matches!(
            err("markersize: 2\nmarker_0: \"1000\""),
            DictionaryError::MissingField { field, .. } if field == "nmarkers"
        ));
        assert!(matches!(
            err("nmarkers: 1\nmarkersize: 2\nmarker_0: \"100\""),
            DictionaryError::BitStringLength {
                expected: 4,
                found: 3,
                ..
            }
        ));
        assert!(matches!(
            err("nmarkers: 1\nmarkersize: 2\nmarker_0: \"10x0\""),
            DictionaryError::BitStringChar { character: 'x', .. }
        ));
        assert!(matches!(
            err("nmarkers: 1\nmarkersize: 9\nmarker_0: \"1\""),
            DictionaryError::InFile { reason, .. }
                if matches!(*reason, DictionaryError::MarkerSizeOutOfRange { marker_size: 9, .. })
        ));
        assert!(matches!(
            err("nmarkers: 1\nmarkersize: 2\nmarker_0: \"1000\"\nmarker_1: \"0001\""),
            DictionaryError::MarkerCountMismatch {
                nmarkers: 1,
                found: 2,
                ..
            }
        ));
        assert!(matches!(
            err("nmarkers: 2\nmarkersize: 2\nmarker_0: \"1000\""),
            DictionaryError::MissingField { field, .. } if field == "marker_1"
        ));
        assert!(matches!(
            err("nmarkers: two\nmarkersize: 2"),
            DictionaryError::BadNumber { field, .. } if field == "nmarkers"
        ));
        assert!(matches!(
            err("just text"),
            DictionaryError::Parse { message, .. } if message.contains("the string \"just text\"")
        ));
    }

    #[test]
    fn id_out_of_range_names_the_count() {
        let d = Dictionary::predefined("4x4_50").unwrap();
        let err = d.bits(50).unwrap_err().to_string();
        assert!(
            err.contains("50 markers") && err.contains("DICT_4X4_50"),
            "{err}"
        );
    }

    #[test]
    fn ratio_identify_agrees_with_binary_identify_on_clean_cells() {
        let d = Dictionary::predefined("5x5_100").unwrap();
        for id in [0usize, 7, 99] {
            for k in 0..4 {
                let code = d.codes()[id][k];
                let ratios: Vec<f32> = (0..25)
                    .map(|i| {
                        if code & (1 << (24 - i)) != 0 {
                            1.0
                        } else {
                            0.0
                        }
                    })
                    .collect();
                let a = d.identify_ratios(&ratios, 0.6, 0.49);
                let b = d.identify_cells(code, 0.6);
                assert_eq!(a, b);
            }
        }
    }

    #[test]
    fn half_white_cell_mismatches_both_colours() {
        // 6x6_250 corrects int(5 * 0.2) = 1 cell: one 0.5 cell is one error, two are too many.
        let d = Dictionary::predefined("6x6_250").unwrap();
        let code = d.codes()[3][0];
        let mut ratios: Vec<f32> = (0..36)
            .map(|i| {
                if code & (1 << (35 - i)) != 0 {
                    1.0
                } else {
                    0.0
                }
            })
            .collect();
        ratios[0] = 0.5;
        let found = d.identify_ratios(&ratios, 0.2, 0.49).unwrap();
        assert_eq!((found.id, found.hamming), (3, 1));
        ratios[1] = 0.5;
        assert!(d
            .identify_ratios(&ratios, 0.2, 0.49)
            .is_none_or(|f| f.id != 3));
        assert!(d.identify_ratios(&ratios[..5], 0.2, 0.49).is_none());
    }

    proptest::proptest! {
        #![proptest_config(crate::test_seed::config(256))]

        #[test]
        fn identify_matches_a_brute_force_search(cells in 0u64..(1 << 16), rate in 0.0f64..1.5) {
            let d = Dictionary::predefined("4x4_250").unwrap();
            let t = (f64::from(d.max_correction_bits()) * rate) as u32;
            let expected = d.codes().iter().enumerate().find_map(|(id, rots)| {
                let dist: Vec<u32> = rots.iter().map(|c| (c ^ cells).count_ones()).collect();
                let min = *dist.iter().min().unwrap();
                (min <= t).then(|| (id, dist.iter().position(|&x| x == min).unwrap() as u8, min))
            });
            let got = d.identify_cells(cells, rate).map(|f| (f.id, f.rotation, f.hamming));
            proptest::prop_assert_eq!(got, expected);
        }
    }
}
