//! The floor map: markers lying on the floor at known world poses, which together define the
//! world frame (one occluded marker then does not lose it).
//!
//! File format (JSON, metres and radians):
//! `{"markers": [{"id": 0, "x": 0, "y": 0, "yaw": 0, "size": 0.05}, ...]}`; `yaw` is the
//! marker's x axis counter-clockwise from the world x axis, `size` (the black square's side)
//! may be left out to take the marker length of the localizer's configuration.

use super::{LocalizeError, Pose2};
use crate::aruco::Board;
use crate::pose::Se3;
use crate::pose::{marker_object_points, MarkerLengths};
use nalgebra::{Matrix3, Rotation3, Vector3};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The largest map file read, bytes (a map of a thousand markers is about 100 kB).
pub const MAX_MAP_FILE_BYTES: u64 = 16 << 20;

/// One floor marker of a [`WorldMap`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MapMarker {
    /// Marker id.
    pub id: u32,
    /// Centre x in the world frame, metres.
    pub x: f64,
    /// Centre y in the world frame, metres.
    pub y: f64,
    /// Direction of the marker's x axis, radians counter-clockwise from world x.
    #[serde(default)]
    pub yaw: f64,
    /// Side of the black square, metres; `None` takes the configuration's marker length.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub size: Option<f64>,
}

impl MapMarker {
    /// The marker's pose on the floor.
    pub fn pose(&self) -> Pose2 {
        Pose2::new(self.x, self.y, self.yaw)
    }
}

/// The JSON reader's message with the Rust type names it gives for the fields
/// (`expected u32`, `expected struct MapMarker`) in the file's own terms.
fn plain_json_message(e: &serde_json::Error) -> String {
    let mut message = e.to_string();
    for (rust, plain) in [
        ("struct WorldMap", "a map {\"markers\": [...]}"),
        (
            "struct MapMarker",
            "a marker {\"id\", \"x\", \"y\", \"yaw\", \"size\"}",
        ),
        ("u32", "a marker id (an integer from 0)"),
        ("f64", "a number (metres or radians)"),
    ] {
        message = message.replace(rust, plain);
    }
    message
}

/// Floor markers at known poses (world frame, z = 0).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct WorldMap {
    /// The markers, each id once.
    pub markers: Vec<MapMarker>,
}

impl WorldMap {
    /// The map of a single world marker at the origin (the world frame's definition).
    pub fn single(id: u32, size_m: Option<f64>) -> Self {
        Self {
            markers: vec![MapMarker {
                id,
                x: 0.0,
                y: 0.0,
                yaw: 0.0,
                size: size_m,
            }],
        }
    }

    /// The markers of a floor board ([`Board`]: a ChArUco board or a grid of markers, as
    /// `overcam board --describe` writes it) as a map, so that the board defines the world
    /// frame with all its markers and stays valid while robots cover some of them.
    ///
    /// The world frame is the board as printed and seen from above: origin at the pattern's
    /// bottom-left outer corner, x along the columns, y towards the top row, z up out of the
    /// floor (right-handed, z up, so every point of the board has x, y ≥ 0). OpenCV's board
    /// frame (`estimatePoseBoard`) has its origin at the top-left, y down the rows and z into
    /// the board; [`world_from_board`] converts between the two.
    pub fn from_board(board: &Board) -> Self {
        let to_world = world_from_board(board);
        let markers = board
            .ids()
            .iter()
            .enumerate()
            .filter_map(|(index, &id)| {
                let corners = board.marker_object_corners(index)?;
                let centre = corners.iter().map(|p| p.coords).sum::<Vector3<f64>>() / 4.0;
                let centre = to_world.apply(&centre);
                // Printed face up, each marker's top edge faces the board's top row: yaw 0.
                Some(MapMarker {
                    id,
                    x: centre.x,
                    y: centre.y,
                    yaw: 0.0,
                    size: Some(board.marker_length()),
                })
            })
            .collect();
        Self { markers }
    }

    /// Parses the JSON format of the module doc and validates it.
    ///
    /// # Errors
    /// [`LocalizeError::BadMap`] for malformed JSON, a repeated id, a non-finite value or a
    /// non-positive size.
    pub fn from_json(text: &str) -> Result<Self, LocalizeError> {
        let map: WorldMap = serde_json::from_str(text).map_err(|e| LocalizeError::BadMap {
            reason: plain_json_message(&e),
        })?;
        map.validate()?;
        Ok(map)
    }

    /// Reads a map file (see [`WorldMap::from_json`]).
    ///
    /// # Errors
    /// [`LocalizeError::MapFile`] when the file cannot be read, else as
    /// [`WorldMap::from_json`].
    pub fn load(path: &Path) -> Result<Self, LocalizeError> {
        let file_error = |reason: String| LocalizeError::MapFile {
            path: path.display().to_string(),
            reason,
        };
        use crate::bounded_read::{read_text, BoundedReadError};
        let text = read_text(path, MAX_MAP_FILE_BYTES).map_err(|e| match e {
            BoundedReadError::Io(e) => file_error(e.to_string()),
            BoundedReadError::TooLarge { .. } => file_error(format!(
                "more than the {MAX_MAP_FILE_BYTES}-byte limit for a map file"
            )),
        })?;
        // Name the file in the content errors too.
        Self::from_json(&text).map_err(|e| match e {
            LocalizeError::BadMap { reason } => LocalizeError::BadMap {
                reason: format!("{}: {reason}", path.display()),
            },
            other => other,
        })
    }

    /// Checks ids are unique and values finite, sizes positive.
    ///
    /// # Errors
    /// [`LocalizeError::BadMap`].
    pub fn validate(&self) -> Result<(), LocalizeError> {
        if self.markers.is_empty() {
            return Err(LocalizeError::BadMap {
                reason: "no markers".into(),
            });
        }
        for (i, m) in self.markers.iter().enumerate() {
            if self.markers[..i].iter().any(|o| o.id == m.id) {
                return Err(LocalizeError::BadMap {
                    reason: format!("marker id {} is listed twice", m.id),
                });
            }
            if ![m.x, m.y, m.yaw].iter().all(|v| v.is_finite()) {
                return Err(LocalizeError::BadMap {
                    reason: format!("marker {} has a pose that is not finite", m.id),
                });
            }
            if let Some(s) = m.size {
                if !(s.is_finite() && s > 0.0) {
                    return Err(LocalizeError::BadMap {
                        reason: format!("marker {} has size {s} (must be positive metres)", m.id),
                    });
                }
            }
        }
        Ok(())
    }

    /// The marker with `id`.
    pub fn get(&self, id: u32) -> Option<&MapMarker> {
        self.markers.iter().find(|m| m.id == id)
    }

    /// World coordinates (metres, z = 0) of a map marker's four corners in the detector's
    /// order, its size from the map or else from `lengths`.
    ///
    /// # Errors
    /// [`LocalizeError::NoMarkerLength`] when neither gives a size.
    pub fn corners_world(
        &self,
        marker: &MapMarker,
        lengths: &MarkerLengths,
    ) -> Result<[Vector3<f64>; 4], LocalizeError> {
        let side = marker
            .size
            .or_else(|| lengths.get(marker.id))
            .ok_or(LocalizeError::NoMarkerLength { id: marker.id })?;
        let rot = Rotation3::from_axis_angle(&Vector3::z_axis(), marker.yaw);
        let t = Vector3::new(marker.x, marker.y, 0.0);
        Ok(marker_object_points(side)?.map(|p| rot * p + t))
    }
}

/// `T_world_board`: from OpenCV's board frame (origin at the top-left of the pattern, x along
/// the columns, y down the rows, z into the board; metres) to the world frame of
/// [`WorldMap::from_board`] (origin at the bottom-left, y up the rows, z out of the board):
/// `(x, y, z) ↦ (x, H − y, −z)` with `H` the pattern's height. A board pose from
/// `estimatePoseBoard` (`T_cam_board`) gives the world as `T_cam_board · T_world_board⁻¹`.
pub fn world_from_board(board: &Board) -> Se3 {
    let (_, height_m) = board.extent_m();
    let flip = Rotation3::from_matrix_unchecked(Matrix3::new(
        1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0,
    ));
    // A board's lengths are finite (its constructors check), so this cannot fail.
    Se3::new(flip, Vector3::new(0.0, height_m, 0.0)).unwrap_or_else(|_| Se3::identity())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn map_json_round_trips_and_size_is_optional() {
        let map = WorldMap::from_json(
            r#"{"markers": [{"id": 0, "x": 0, "y": 0, "yaw": 0, "size": 0.05},
                            {"id": 7, "x": 0.8, "y": -0.2, "yaw": 1.57}]}"#,
        )
        .unwrap();
        assert_eq!(map.markers.len(), 2);
        assert_eq!(map.get(7).unwrap().size, None);
        let back = WorldMap::from_json(&serde_json::to_string(&map).unwrap()).unwrap();
        assert_eq!(back, map);
        let lengths = MarkerLengths::uniform(0.1).unwrap();
        let c = map.corners_world(map.get(7).unwrap(), &lengths).unwrap();
        let centre = c.iter().sum::<Vector3<f64>>() / 4.0;
        assert!((centre - Vector3::new(0.8, -0.2, 0.0)).norm() < 1e-12);
        assert!(((c[1] - c[0]).norm() - 0.1).abs() < 1e-12);
    }

    /// Each board marker's map corners (from its centre, yaw and size) are its board corners
    /// moved into the world frame, in the same (clockwise from top-left) order, inside the
    /// positive quadrant, z up.
    #[test]
    fn a_board_map_puts_every_marker_where_the_board_has_it() {
        use crate::aruco::{BoardSpec, Dictionary};
        let charuco = BoardSpec::parse(
            r#"{"kind": "charuco", "squares": [5, 4], "square_length": 0.04,
                "marker_length": 0.03, "dictionary": "DICT_4X4_50", "legacy": true}"#,
        )
        .unwrap()
        .build()
        .unwrap();
        let grid = Board::Grid(
            crate::aruco::GridBoard::new(
                (4, 3),
                0.05,
                0.01,
                Dictionary::predefined("4x4_50").unwrap().clone(),
            )
            .unwrap()
            .with_first_id(10)
            .unwrap(),
        );
        let lengths = MarkerLengths::default();
        for board in [charuco, grid] {
            let map = WorldMap::from_board(&board);
            map.validate().unwrap();
            assert_eq!(map.markers.len(), board.ids().len());
            let (w, h) = board.extent_m();
            let t = world_from_board(&board);
            for (index, m) in map.markers.iter().enumerate() {
                assert_eq!(m.id, board.ids()[index]);
                let ours = map.corners_world(m, &lengths).unwrap();
                let theirs = board.marker_object_corners(index).unwrap();
                for (a, b) in ours.iter().zip(&theirs) {
                    let b = t.apply(&b.coords);
                    assert!((a - b).norm() < 1e-12, "{a} vs {b}");
                    let inside = |v: f64, end: f64| (-1e-12..=end + 1e-12).contains(&v);
                    assert!(inside(a.x, w) && inside(a.y, h), "{a}");
                }
            }
            // z up: the board's z (into the print) is the world's −z.
            let z = t.rotation() * Vector3::z();
            assert!((z + Vector3::z()).norm() < 1e-12);
        }
    }

    #[test]
    fn bad_maps_name_the_problem() {
        for (text, needle) in [
            (r#"{"markers": []}"#, "no markers"),
            (
                r#"{"markers": [{"id": 1, "x": 0, "y": 0}, {"id": 1, "x": 1, "y": 0}]}"#,
                "twice",
            ),
            (
                r#"{"markers": [{"id": 1, "x": 0, "y": 0, "size": -1}]}"#,
                "size",
            ),
            (r#"{"markers": [{"id": 1}]}"#, "missing field"),
        ] {
            let err = WorldMap::from_json(text).unwrap_err().to_string();
            assert!(err.contains(needle), "{text}: {err}");
        }
        let missing = WorldMap::load(Path::new("/nonexistent/map.json")).unwrap_err();
        assert!(missing.to_string().contains("/nonexistent/map.json"));
    }
}
