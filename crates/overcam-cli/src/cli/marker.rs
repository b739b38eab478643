//! `overcam marker`: draw one marker to print, as a PNG identical to OpenCV's
//! `generateImageMarker` or as an SVG whose black square has an exact size in millimetres.

use anyhow::{bail, Context};
use overcam::aruco::{marker_image, marker_svg, Dictionary, DEFAULT_QUIET_ZONE_CELLS};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Arguments of `overcam marker`.
///
/// The output is SVG with `--svg` or when the output name ends in `.svg`, else PNG. `-o -` writes
/// to standard output.
#[derive(Debug, clap::Args)]
#[command(after_help = "Examples:\n  \
    overcam marker --dict 4x4_50 --id 7 --pixels 200 -o m.png\n  \
    overcam marker --dict DICT_6X6_250 --id 3 --svg --size-mm 50 -o m.svg\n  \
    overcam marker --dict my_dict.yml --id 0 -o m.png\n  \
    overcam marker --list")]
pub struct Args {
    /// Dictionary: a predefined name (4x4_50 or DICT_4X4_50, case-insensitive; see --list) or a
    /// dictionary YAML file as OpenCV's writeDictionary writes it.
    #[arg(short, long, default_value = "4x4_50", value_name = "NAME|FILE")]
    dict: std::ffi::OsString,

    /// Marker id, 0 to the dictionary's size minus one.
    #[arg(short, long, required_unless_present = "list")]
    id: Option<usize>,

    /// Output file (`.png` or `.svg`), `-` for standard output.
    #[arg(short, long, required_unless_present = "list", value_name = "FILE")]
    output: Option<PathBuf>,

    /// PNG side in pixels, including the black border (as OpenCV's sidePixels), 1 to 16384.
    #[arg(
        short,
        long,
        default_value_t = 200,
        value_name = "PX",
        value_parser = clap::value_parser!(u32).range(1..=i64::from(overcam::image_io::MAX_IMAGE_SIDE_PX))
    )]
    pixels: u32,

    /// Write SVG instead of PNG (also chosen by an output name ending in .svg).
    #[arg(long)]
    svg: bool,

    /// SVG: side of the black square (data cells plus black border) when printed at 100 %, mm,
    /// 0.1 to 10000.
    #[arg(
        long,
        default_value_t = 50.0,
        value_name = "MM",
        allow_negative_numbers = true,
        value_parser = super::common::number_in(0.1, 10_000.0, "millimetres")
    )]
    size_mm: f64,

    /// Width of the black border, cells (OpenCV's borderBits), 1 to 16.
    #[arg(
        short,
        long,
        default_value_t = 1,
        value_name = "CELLS",
        value_parser = clap::value_parser!(u32).range(1..=16)
    )]
    border_bits: u32,

    /// SVG: white margin around the black border, cells, 0 to 64.
    #[arg(
        long,
        default_value_t = DEFAULT_QUIET_ZONE_CELLS,
        value_name = "CELLS",
        value_parser = clap::value_parser!(u32).range(0..=64)
    )]
    quiet_zone: u32,

    /// List the predefined dictionaries (name, cells per side, markers, correctable bits).
    #[arg(long, conflicts_with_all = ["id", "output"])]
    list: bool,
}

/// Runs the subcommand.
pub fn run(args: &Args) -> anyhow::Result<ExitCode> {
    if args.list {
        list()?;
        return Ok(ExitCode::SUCCESS);
    }
    let (Some(id), Some(output)) = (args.id, args.output.as_deref()) else {
        bail!("--id and --output are required (or --list)");
    };
    let dict = super::common::load_dictionary(&args.dict)?;
    if output != Path::new("-") {
        if super::common::names_folder(output) || output.is_dir() {
            bail!(
                "cannot write {}: that names a folder; give a file name (e.g. {})",
                output.display(),
                output.join(format!("marker{id}.png")).display()
            );
        }
        super::common::output_parent(output, "-o")?;
        super::common::check_not_an_input(output, &[Path::new(&args.dict)])?;
    }
    let is_svg = args.svg
        || output
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("svg"));
    let bytes = if is_svg {
        marker_svg(&dict, id, args.size_mm, args.border_bits, args.quiet_zone)?.into_bytes()
    } else {
        let img = marker_image(&dict, id, args.pixels, args.border_bits)?;
        let mut png = std::io::Cursor::new(Vec::new());
        img.write_to(&mut png, image::ImageFormat::Png)
            .context("cannot encode the PNG")?;
        png.into_inner()
    };
    write_output(output, &bytes)?;
    if output != Path::new("-") {
        if is_svg {
            eprintln!(
                "overcam: wrote {}: {} id {id}, black square {} mm (print at 100 %)",
                output.display(),
                dict.label(),
                args.size_mm
            );
        } else {
            eprintln!(
                "overcam: wrote {}: {} id {id}, {} x {} px",
                output.display(),
                dict.label(),
                args.pixels,
                args.pixels
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// Writes the file (atomically, [`super::common::write_output`]) or standard output for `-`.
fn write_output(output: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    if output == Path::new("-") {
        let mut out = std::io::stdout().lock();
        out.write_all(bytes)?;
        out.flush()?;
        return Ok(());
    }
    super::common::write_output(output, bytes)
}

fn list() -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    writeln!(
        out,
        "{:<16} {:<6} {:>7} {:>15}  opencv",
        "name", "cells", "markers", "correction_bits"
    )?;
    for name in Dictionary::predefined_names() {
        let d = Dictionary::predefined(name)?;
        writeln!(
            out,
            "{:<16} {:<6} {:>7} {:>15}  {}",
            name,
            format!("{0}x{0}", d.marker_size()),
            d.len(),
            d.max_correction_bits(),
            d.label()
        )?;
    }
    out.flush()?;
    Ok(())
}
