//! `overcam board`: a ChArUco board, a grid of markers or a chessboard to print, as an SVG or
//! PDF of true size (millimetres, a white quiet zone, the parameters printed below the board;
//! the PDF is the SVG's drawing re-encoded, so both show the same rectangles) or a
//! PNG (for ChArUco and grid boards, pixel for pixel OpenCV's `generateImage` for the same size
//! and margin). `--describe FILE` also writes the board description that `overcam charuco
//! --board` reads. The board options are shared with `overcam charuco` ([`BoardArgs`]).
//! `overcam board guess` names the board in photos from its markers alone
//! ([`overcam::aruco::guess_board`]) and writes that description.

use anyhow::{bail, Context};
use overcam::aruco::{chessboard_image, chessboard_svg, BoardSpec, CharucoBoard, GridBoard};
use overcam::aruco::{guess_board, Detector, DetectorParameters, GuessedBoard, Marker};
use overcam::image_io::ImageLimits;
use rayon::prelude::*;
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
    overcam board chessboard --squares 10x7 --square 0.025 --out chess.svg\n  \
    overcam board guess --dictionary DICT_4X4_250 photos/*.jpg --out board.json")]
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
    /// Name the ChArUco or grid board in photos from the markers detected: prints its
    /// description (what --describe writes, plus "guess": detections explained, ids seen) on
    /// stdout, the ranked candidates on stderr; --out writes the description alone.
    Guess(GuessArgs),
}

/// Arguments of `overcam board guess`.
#[derive(Debug, clap::Args)]
struct GuessArgs {
    /// Dictionary of the markers: a predefined name (DICT_4X4_250, 4x4_250) or a dictionary
    /// YAML file.
    #[arg(long, value_name = "NAME|FILE")]
    dictionary: std::ffi::OsString,
    /// Side of a ChArUco square, metres (the photos give only ratios; default 1, lengths in
    /// squares). Corner detection does not need it, poses and calibration do.
    #[arg(long, value_name = "METRES", value_parser = super::common::number_in(1e-5, 100.0, "metres"), conflicts_with = "marker")]
    square: Option<f64>,
    /// Side of a marker, metres (the other lengths follow from the ratios measured).
    #[arg(long, value_name = "METRES", value_parser = super::common::number_in(1e-5, 100.0, "metres"))]
    marker: Option<f64>,
    /// Also write the description to this file (for `overcam charuco --board FILE`).
    #[arg(long, short, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Worker threads, 1 to 256 (default: all cores).
    #[arg(long, value_name = "N", value_parser = super::common::threads_parser())]
    threads: Option<usize>,
    /// Photos of one board (PNG or JPEG).
    #[arg(required = true, value_name = "IMAGE")]
    images: Vec<PathBuf>,
}

/// Where and how to draw.
#[derive(Debug, clap::Args)]
struct OutArgs {
    /// Output file: `.svg` or `.pdf` (true size, vector) or `.png`.
    #[arg(long, short, value_name = "FILE")]
    out: PathBuf,
    /// SVG and PDF: white quiet zone around the board, millimetres.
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

/// PDF points per millimetre (72 points an inch, 25.4 mm an inch).
const PT_PER_MM: f64 = 72.0 / 25.4;

/// The board SVG (the library's one vector description of a board: true size in mm, black
/// rectangles and run paths, the caption) re-encoded as a one-page PDF of the same size:
/// the same rectangles as filled paths, the caption in Helvetica (a base-14 font, not
/// embedded). Only the elements the library writes are read; anything else is an error.
fn pdf_of_board_svg(svg: &str) -> anyhow::Result<Vec<u8>> {
    use pdf_writer::{Content, Name, Pdf, Rect, Ref, Str};
    let attr = |tag: &str, name: &str| -> Option<f64> {
        let start = tag.find(&format!(" {name}=\""))? + name.len() + 3;
        let len = tag[start..].find('"')?;
        tag[start..start + len].trim_end_matches("mm").parse().ok()
    };
    let (mut width_mm, mut height_mm) = (None, None);
    let mut black: Vec<[f64; 4]> = Vec::new();
    let mut caption: Option<(f64, f64, f64, String)> = None;
    let mut in_black = false;
    for line in svg.lines() {
        let line = line.trim();
        if line.starts_with("<svg ") {
            width_mm = attr(line, "width");
            height_mm = attr(line, "height");
        } else if line.starts_with("<g ") {
            in_black = true;
        } else if line == "</g>" {
            in_black = false;
        } else if in_black && line.starts_with("<rect ") {
            let r = ["x", "y", "width", "height"].map(|a| attr(line, a));
            let [Some(x), Some(y), Some(w), Some(h)] = r else {
                bail!("internal: unexpected board SVG element {line}");
            };
            black.push([x, y, w, h]);
        } else if in_black && line.starts_with("<path d=\"M") {
            // M{x} {y}h{w}v{h}h-{w}z: one run of black cells.
            let d = line
                .trim_start_matches("<path d=\"M")
                .trim_end_matches("z\"/>");
            let nums: Vec<f64> = d
                .split([' ', 'h', 'v'])
                .filter(|t| !t.is_empty())
                .map(str::parse)
                .collect::<Result<_, _>>()
                .with_context(|| format!("internal: unexpected board SVG path {line}"))?;
            let [x, y, w, h, _] = nums[..] else {
                bail!("internal: unexpected board SVG path {line}");
            };
            black.push([x, y, w, h]);
        } else if line.starts_with("<text ") {
            let (Some(x), Some(y), Some(size)) =
                (attr(line, "x"), attr(line, "y"), attr(line, "font-size"))
            else {
                bail!("internal: unexpected board SVG text {line}");
            };
            let text = line
                .split_once('>')
                .and_then(|(_, rest)| rest.rsplit_once("</text>"))
                .map(|(t, _)| t)
                .unwrap_or_default()
                .replace("&lt;", "<")
                .replace("&gt;", ">")
                .replace("&quot;", "\"")
                .replace("&apos;", "'")
                .replace("&amp;", "&");
            caption = Some((x, y, size, text));
        }
    }
    let (Some(width_mm), Some(height_mm)) = (width_mm, height_mm) else {
        bail!("internal: the board SVG has no size");
    };
    let (w_pt, h_pt) = (width_mm * PT_PER_MM, height_mm * PT_PER_MM);
    let (catalog, pages, page, font, contents) = (
        Ref::new(1),
        Ref::new(2),
        Ref::new(3),
        Ref::new(4),
        Ref::new(5),
    );
    let mut content = Content::new();
    // Millimetres with y down (the SVG's frame) to points with y up (the page's).
    let k = PT_PER_MM as f32;
    content.save_state();
    content.transform([k, 0.0, 0.0, -k, 0.0, h_pt as f32]);
    content.set_fill_gray(0.0);
    for [x, y, w, h] in &black {
        content.rect(*x as f32, *y as f32, *w as f32, *h as f32);
    }
    if !black.is_empty() {
        content.fill_nonzero();
    }
    content.restore_state();
    if let Some((x, y, size, text)) = &caption {
        // Helvetica's built-in encoding covers ASCII: anything else prints as '?'.
        let ascii: Vec<u8> = text
            .chars()
            .map(|c| {
                if c.is_ascii() && !c.is_ascii_control() {
                    c as u8
                } else {
                    b'?'
                }
            })
            .collect();
        content.set_fill_gray(0.0);
        content.begin_text();
        content.set_font(Name(b"F1"), (size * PT_PER_MM) as f32);
        content.next_line((x * PT_PER_MM) as f32, (h_pt - y * PT_PER_MM) as f32);
        content.show(Str(&ascii));
        content.end_text();
    }
    let stream = content.finish();
    let mut pdf = Pdf::new();
    pdf.catalog(catalog).pages(pages);
    pdf.pages(pages).kids([page]).count(1);
    {
        let mut p = pdf.page(page);
        p.media_box(Rect::new(0.0, 0.0, w_pt as f32, h_pt as f32));
        p.parent(pages);
        p.contents(contents);
        p.resources().fonts().pair(Name(b"F1"), font);
    }
    pdf.type1_font(font).base_font(Name(b"Helvetica"));
    pdf.stream(contents, &stream);
    Ok(pdf.finish())
}

/// Pixels per millimetre at 300 dpi, the default PNG resolution (a print shop's usual).
const PX_PER_MM: f64 = 300.0 / 25.4;

/// Runs `overcam board`.
pub fn run(args: &Args, limits: &ImageLimits) -> anyhow::Result<ExitCode> {
    let (out, drawn): (&OutArgs, Drawn) = match &args.kind {
        Kind::Guess(guess) => return run_guess(guess, limits),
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
    let is_pdf = out
        .out
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("pdf"));
    if !is_svg && !is_png && !is_pdf {
        bail!(
            "--out {}: give a .svg, .pdf or .png file name",
            out.out.display()
        );
    }
    let bytes = if is_svg || is_pdf {
        let svg = match &drawn.what {
            Board::Charuco(b) => b.svg(1000.0, out.margin_mm, out.border_bits)?,
            Board::Grid(b) => b.svg(1000.0, out.margin_mm, out.border_bits)?,
            Board::Chessboard(sq, s) => chessboard_svg(*sq, *s, 1000.0, out.margin_mm)?,
        };
        if is_pdf {
            pdf_of_board_svg(&svg)?
        } else {
            svg.into_bytes()
        }
    } else {
        let margin = out
            .margin_px
            .unwrap_or((out.margin_mm * PX_PER_MM).round() as u32);
        let draw = |w: u32, h: u32| match &drawn.what {
            Board::Charuco(b) => b.image(w, h, margin, out.border_bits),
            Board::Grid(b) => b.image(w, h, margin, out.border_bits),
            Board::Chessboard(sq, _) => chessboard_image(*sq, w, h, margin),
        };
        let img = match out.pixels {
            Some((w, h)) => draw(w, h)?,
            None => {
                let px = |m: f64| (m * 1000.0 * PX_PER_MM).round() as u64 + 2 * u64::from(margin);
                let (w, h) = (px(drawn.size_m.0), px(drawn.size_m.1));
                let max = u64::from(overcam::image_io::MAX_IMAGE_SIDE_PX);
                if w + 2 > max || h + 2 > max {
                    bail!(
                        "the board at 300 dpi is {w}x{h} px, beyond {max} px a side: give --pixels"
                    );
                }
                let (w, h) = (w as u32, h as u32);
                // generateImage scales x and y separately and refuses a marker that rounds one
                // pixel past the area (a 5x4 grid of 40 mm markers 10 mm apart does): the
                // default size then grows by a pixel or two, under 0.2 mm at 300 dpi.
                let grown = [(0, 1), (1, 0), (1, 1), (0, 2), (2, 0), (2, 2)];
                match draw(w, h) {
                    Ok(img) => img,
                    Err(first) => grown
                        .iter()
                        .find_map(|&(dw, dh)| draw(w + dw, h + dh).ok())
                        .ok_or(first)?,
                }
            }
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
        if is_svg || is_pdf {
            ", print at 100 %"
        } else {
            ""
        }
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

/// `overcam board guess`: detect the markers in every photo (a photo that cannot be read is
/// reported and left out), guess the board, print its description.
fn run_guess(args: &GuessArgs, limits: &ImageLimits) -> anyhow::Result<ExitCode> {
    let dictionary = super::common::load_dictionary(&args.dictionary)?;
    let dictionary_name = args.dictionary.to_string_lossy().into_owned();
    // Checked once here, so a bad option is one error and not one per image.
    Detector::new(dictionary.clone(), DetectorParameters::default())?;
    if let Some(out) = &args.out {
        super::common::output_parent(out, "--out")?;
        let inputs: Vec<&Path> = args.images.iter().map(PathBuf::as_path).collect();
        super::common::check_not_an_input(out, &inputs)?;
    }
    super::common::thread_pool(args.threads)?;
    let found: Vec<anyhow::Result<Vec<Marker>>> = args
        .images
        .par_iter()
        .map_init(
            || Detector::new(dictionary.clone(), DetectorParameters::default()),
            |det, path| {
                let det = det.as_mut().map_err(|e| anyhow::anyhow!("{e}"))?;
                let gray = super::common::open_gray(path, limits)?;
                Ok(det.detect(&gray)?.markers)
            },
        )
        .collect();
    let mut failures = super::common::Failures::default();
    let mut views = Vec::new();
    for (path, result) in args.images.iter().zip(found) {
        match result {
            Ok(markers) => {
                eprintln!("overcam: {}: {} markers", path.display(), markers.len());
                views.push(markers);
            }
            Err(err) => failures.report(path, &super::common::error_text(&err)),
        }
    }
    if views.is_empty() {
        bail!("no photo could be read, so no board can be guessed");
    }
    let guess = guess_board(&views, &dictionary)
        .with_context(|| format!("cannot name the board in {} photos", views.len()))?;
    if let (GuessedBoard::Grid { .. }, Some(_)) = (&guess.best.board, args.square) {
        bail!("--square: the board is a grid of markers; give --marker METRES");
    }
    let length = match (&guess.best.board, args.square, args.marker) {
        (_, Some(square), _) => square,
        // The description carries the ratio to three decimals: the square follows from it.
        (GuessedBoard::Charuco { marker_ratio, .. }, None, Some(marker)) => {
            marker / overcam::aruco::round_ratio(*marker_ratio)
        }
        (GuessedBoard::Grid { .. }, None, Some(marker)) => marker,
        (_, None, None) => {
            eprintln!(
                "overcam: lengths are in units of a {} (give --square or --marker METRES for metres)",
                match guess.best.board {
                    GuessedBoard::Charuco { .. } => "square",
                    GuessedBoard::Grid { .. } => "marker",
                }
            );
            1.0
        }
    };
    let spec = guess.best.board.spec(&dictionary_name, length);
    // Refused here rather than in `overcam charuco --board` later.
    spec.build().context("the board guessed cannot be built")?;
    for (rank, c) in std::iter::once(&guess.best)
        .chain(&guess.runners_up)
        .enumerate()
    {
        eprintln!(
            "overcam: {}. {}: {} of {} markers predicted by their neighbours (score {:.3}, rms {:.3} marker sides)",
            rank + 1,
            c.board,
            c.inliers,
            c.tested,
            c.score(),
            c.rms_sides
        );
    }
    eprintln!("overcam: note: {}", guess.caveat());
    if let Some(out) = &args.out {
        super::common::write_output(out, spec.to_json().as_bytes())?;
        eprintln!("overcam: wrote {}", out.display());
    }
    // The description's own fields plus "guess" (which the board file reader ignores), so
    // the line saved as it is is a board file too.
    let mut line = serde_json::to_value(&spec).context("internal: board description")?;
    line["guess"] = serde_json::json!({
        "detections_explained": guess.best.inliers,
        "detections_tested": guess.best.tested,
        "rms_marker_sides": guess.best.rms_sides,
        "ids_seen": guess.ids_seen,
        "id_range": [guess.id_range.0, guess.id_range.1],
        "photos": views.len(),
        "caveat": guess.caveat(),
    });
    println!("{line}");
    Ok(failures.exit_code())
}
