//! `overcam board`: a ChArUco board, a grid of markers or a chessboard to print, as an SVG of
//! true size (millimetres, a white quiet zone, the parameters printed below the board) or a
//! PNG (for ChArUco and grid boards, pixel for pixel OpenCV's `generateImage` for the same size
//! and margin). `--describe FILE` also writes the board description that `overcam charuco
//! --board` reads. The board options are shared with `overcam charuco` ([`BoardArgs`]).

use anyhow::{bail, Context};
use overcam::aruco::{chessboard_image, chessboard_svg, BoardSpec, CharucoBoard, GridBoard};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Largest board side, squares or markers: beyond any printable board, small enough that the
/// ids of a ChArUco board fit every dictionary's numbering.
const MAX_BOARD_SIDE: u32 = 200;

/// Value parser of a board size COLSxROWS, each 1 to [`MAX_BOARD_SIDE`].
pub fn board_side(text: &str) -> Result<(u32, u32), String> {
    let (a, b) = text
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("'{text}' is not COLSxROWS (e.g. 7x5)"))?;
    let parse = |s: &str| -> Result<u32, String> {
        let v: u32 = s
            .trim()
            .parse()
            .map_err(|_| format!("'{s}' is not a whole number"))?;
        if (1..=MAX_BOARD_SIDE).contains(&v) {
            Ok(v)
        } else {
            Err(format!("{v} is outside 1..={MAX_BOARD_SIDE}"))
        }
    };
    Ok((parse(a)?, parse(b)?))
}

/// The board options of `overcam charuco` (and of `overcam board charuco`): a description
/// file, or the board's parameters.
#[derive(Debug, clap::Args)]
pub struct BoardArgs {
    /// Board description file (JSON or YAML, as `overcam board --describe` writes it).
    #[arg(long, value_name = "FILE", conflicts_with_all = ["squares", "square", "marker", "dictionary", "legacy", "first_id"])]
    board: Option<PathBuf>,
    /// Squares across x down (OpenCV's size), e.g. 7x5.
    #[arg(long, value_name = "COLSxROWS", value_parser = board_side, required_unless_present = "board")]
    squares: Option<(u32, u32)>,
    /// Side of a chessboard square, metres.
    #[arg(long, value_name = "METRES", value_parser = super::common::number_in(1e-5, 100.0, "metres"), required_unless_present = "board")]
    square: Option<f64>,
    /// Side of a marker (black border included), metres; smaller than --square.
    #[arg(long, value_name = "METRES", value_parser = super::common::number_in(1e-5, 100.0, "metres"), required_unless_present = "board")]
    marker: Option<f64>,
    /// Dictionary: a predefined name (DICT_5X5_100, 5x5_100) or a dictionary YAML file.
    #[arg(long, value_name = "NAME|FILE", required_unless_present = "board")]
    dictionary: Option<String>,
    /// OpenCV's legacy layout (before 4.6, and calib.io's boards): with an even number of rows,
    /// the top-left square holds a marker.
    #[arg(long)]
    legacy: bool,
    /// Id of the first marker (the others follow).
    #[arg(long, value_name = "ID", default_value_t = 0)]
    first_id: u32,
}

impl BoardArgs {
    /// The ChArUco board these options describe.
    pub fn charuco(&self) -> anyhow::Result<CharucoBoard> {
        let spec = self.spec()?;
        match spec.build()? {
            overcam::aruco::Board::Charuco(b) => Ok(b),
            overcam::aruco::Board::Grid(_) => bail!(
                "{}: describes a grid board; this command needs a ChArUco board",
                self.board
                    .as_deref()
                    .unwrap_or(Path::new("--board"))
                    .display()
            ),
        }
    }

    fn spec(&self) -> anyhow::Result<BoardSpec> {
        if let Some(path) = &self.board {
            return Ok(BoardSpec::load(path)?);
        }
        let (Some(squares), Some(square), Some(marker), Some(dictionary)) = (
            self.squares,
            self.square,
            self.marker,
            self.dictionary.clone(),
        ) else {
            bail!("give --board FILE, or --squares, --square, --marker and --dictionary");
        };
        Ok(BoardSpec::Charuco {
            squares: [squares.0, squares.1],
            square_length: square,
            marker_length: marker,
            dictionary,
            legacy: self.legacy,
            first_id: self.first_id,
        })
    }
}

/// Arguments of `overcam board`.
#[derive(Debug, clap::Args)]
#[command(after_help = "Examples:\n  \
    overcam board charuco --squares 7x5 --square 0.04 --marker 0.03 --dictionary DICT_5X5_100 --out board.svg\n  \
    overcam board charuco --squares 7x5 --square 0.04 --marker 0.03 --dictionary DICT_5X5_100 --out board.png --pixels 1400x1000 --margin-px 20\n  \
    overcam board grid --markers 4x3 --marker 0.05 --separation 0.01 --dictionary DICT_4X4_50 --out floor.svg --describe floor.json\n  \
    overcam board chessboard --squares 10x7 --square 0.025 --out chess.svg")]
pub struct Args {
    #[command(subcommand)]
    kind: Kind,
}

#[derive(Debug, clap::Subcommand)]
enum Kind {
    /// A ChArUco board (cv::aruco::CharucoBoard).
    Charuco {
        #[command(flatten)]
        board: BoardArgs,
        #[command(flatten)]
        out: OutArgs,
    },
    /// A grid of markers (cv::aruco::GridBoard).
    Grid {
        /// Markers across x down, e.g. 4x3.
        #[arg(long, value_name = "COLSxROWS", value_parser = board_side)]
        markers: (u32, u32),
        /// Side of a marker (black border included), metres.
        #[arg(long, value_name = "METRES", value_parser = super::common::number_in(1e-5, 100.0, "metres"))]
        marker: f64,
        /// Gap between neighbouring markers, metres.
        #[arg(long, value_name = "METRES", value_parser = super::common::number_in(1e-5, 100.0, "metres"))]
        separation: f64,
        /// Dictionary: a predefined name or a dictionary YAML file.
        #[arg(long, value_name = "NAME|FILE")]
        dictionary: String,
        /// Id of the first marker (the others follow, row-major).
        #[arg(long, value_name = "ID", default_value_t = 0)]
        first_id: u32,
        #[command(flatten)]
        out: OutArgs,
    },
    /// A plain chessboard (for `overcam calibrate --board`: inner corners = squares − 1).
    Chessboard {
        /// Squares across x down, e.g. 10x7 (9x6 inner corners).
        #[arg(long, value_name = "COLSxROWS", value_parser = board_side)]
        squares: (u32, u32),
        /// Side of a square, metres.
        #[arg(long, value_name = "METRES", value_parser = super::common::number_in(1e-5, 100.0, "metres"))]
        square: f64,
        #[command(flatten)]
        out: OutArgs,
    },
}

/// Where and how to draw.
#[derive(Debug, clap::Args)]
struct OutArgs {
    /// Output file: `.svg` (true size) or `.png`.
    #[arg(long, short, value_name = "FILE")]
    out: PathBuf,
    /// SVG: white quiet zone around the board, millimetres.
    #[arg(long, value_name = "MM", default_value_t = 10.0, value_parser = super::common::number_in(0.0, 1000.0, "millimetres"))]
    margin_mm: f64,
    /// PNG size in pixels, e.g. 1400x1000 (OpenCV's outSize; default: the board at 300 dpi
    /// plus the margin).
    #[arg(long, value_name = "WxH", value_parser = pixels)]
    pixels: Option<(u32, u32)>,
    /// PNG: white margin, pixels (OpenCV's marginSize; default: --margin-mm at 300 dpi).
    #[arg(long, value_name = "PX", value_parser = clap::value_parser!(u32).range(0..=4096))]
    margin_px: Option<u32>,
    /// Black border of each marker, cells (OpenCV's borderBits), 1 to 16.
    #[arg(long, value_name = "CELLS", default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=16))]
    border_bits: u32,
    /// Also write the board description (JSON) that `overcam charuco --board` reads.
    #[arg(long, value_name = "FILE")]
    describe: Option<PathBuf>,
}

fn pixels(text: &str) -> Result<(u32, u32), String> {
    let (a, b) = text
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("'{text}' is not WIDTHxHEIGHT (e.g. 1400x1000)"))?;
    let max = overcam::image_io::MAX_IMAGE_SIDE_PX;
    let parse = |s: &str| -> Result<u32, String> {
        let v: u32 = s
            .trim()
            .parse()
            .map_err(|_| format!("'{s}' is not a whole number"))?;
        if (1..=max).contains(&v) {
            Ok(v)
        } else {
            Err(format!("{v} is outside 1..={max} pixels"))
        }
    };
    Ok((parse(a)?, parse(b)?))
}

/// Pixels per millimetre at 300 dpi, the default PNG resolution (a print shop's usual).
const PX_PER_MM: f64 = 300.0 / 25.4;

/// Runs `overcam board`.
pub fn run(args: &Args) -> anyhow::Result<ExitCode> {
    let (out, drawn): (&OutArgs, Drawn) = match &args.kind {
        Kind::Charuco { board, out } => {
            let spec = board.spec()?;
            let b = board.charuco()?;
            let (w, h) = (
                f64::from(b.squares().0) * b.square_length(),
                f64::from(b.squares().1) * b.square_length(),
            );
            (
                out,
                Drawn {
                    spec: Some(spec),
                    size_m: (w, h),
                    what: Board::Charuco(b),
                },
            )
        }
        Kind::Grid {
            markers,
            marker,
            separation,
            dictionary,
            first_id,
            out,
        } => {
            let spec = BoardSpec::Grid {
                markers: [markers.0, markers.1],
                marker_length: *marker,
                separation: *separation,
                dictionary: dictionary.clone(),
                first_id: *first_id,
            };
            let overcam::aruco::Board::Grid(b) = spec.build()? else {
                bail!("internal: a grid description built another board");
            };
            let w = f64::from(markers.0) * marker + f64::from(markers.0 - 1) * separation;
            let h = f64::from(markers.1) * marker + f64::from(markers.1 - 1) * separation;
            (
                out,
                Drawn {
                    spec: Some(spec),
                    size_m: (w, h),
                    what: Board::Grid(b),
                },
            )
        }
        Kind::Chessboard {
            squares,
            square,
            out,
        } => {
            if squares.0 < 2 || squares.1 < 2 {
                bail!(
                    "a chessboard needs at least 2x2 squares (one inner corner), got {}x{}",
                    squares.0,
                    squares.1
                );
            }
            let size_m = (f64::from(squares.0) * square, f64::from(squares.1) * square);
            (
                out,
                Drawn {
                    spec: None,
                    size_m,
                    what: Board::Chessboard(*squares, *square),
                },
            )
        }
    };
    if out.describe.is_some() && drawn.spec.is_none() {
        bail!("--describe: a plain chessboard has no description file (give --board COLSxROWS of inner corners to calibrate)");
    }
    super::common::output_parent(&out.out, "--out")?;
    let is_svg = out
        .out
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("svg"));
    let is_png = out
        .out
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("png"));
    if !is_svg && !is_png {
        bail!("--out {}: give a .svg or .png file name", out.out.display());
    }
    let bytes = if is_svg {
        match &drawn.what {
            Board::Charuco(b) => b.svg(1000.0, out.margin_mm, out.border_bits)?,
            Board::Grid(b) => b.svg(1000.0, out.margin_mm, out.border_bits)?,
            Board::Chessboard(sq, s) => chessboard_svg(*sq, *s, 1000.0, out.margin_mm)?,
        }
        .into_bytes()
    } else {
        let margin = out
            .margin_px
            .unwrap_or((out.margin_mm * PX_PER_MM).round() as u32);
        let (w, h) = match out.pixels {
            Some(p) => p,
            None => {
                let px = |m: f64| (m * 1000.0 * PX_PER_MM).round() as u64 + 2 * u64::from(margin);
                let (w, h) = (px(drawn.size_m.0), px(drawn.size_m.1));
                let max = u64::from(overcam::image_io::MAX_IMAGE_SIDE_PX);
                if w > max || h > max {
                    bail!(
                        "the board at 300 dpi is {w}x{h} px, beyond {max} px a side: give --pixels"
                    );
                }
                (w as u32, h as u32)
            }
        };
        let img = match &drawn.what {
            Board::Charuco(b) => b.image(w, h, margin, out.border_bits)?,
            Board::Grid(b) => b.image(w, h, margin, out.border_bits)?,
            Board::Chessboard(sq, _) => chessboard_image(*sq, w, h, margin)?,
        };
        let mut png = std::io::Cursor::new(Vec::new());
        img.write_to(&mut png, image::ImageFormat::Png)
            .context("cannot encode the PNG")?;
        png.into_inner()
    };
    super::common::write_output(&out.out, &bytes)?;
    if let (Some(path), Some(spec)) = (&out.describe, &drawn.spec) {
        super::common::output_parent(path, "--describe")?;
        super::common::write_output(path, spec.to_json().as_bytes())?;
        eprintln!("overcam: wrote {}", path.display());
    }
    eprintln!(
        "overcam: wrote {} ({:.1} x {:.1} mm board{})",
        out.out.display(),
        drawn.size_m.0 * 1000.0,
        drawn.size_m.1 * 1000.0,
        if is_svg { ", print at 100 %" } else { "" }
    );
    Ok(ExitCode::SUCCESS)
}

enum Board {
    Charuco(CharucoBoard),
    Grid(GridBoard),
    Chessboard((u32, u32), f64),
}

struct Drawn {
    spec: Option<BoardSpec>,
    size_m: (f64, f64),
    what: Board,
}
