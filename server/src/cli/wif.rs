//! `twill wif FILE`: a WIF file read as the server reads it, so a weaver
//! can check a draft before sending it: the drawdown (ASCII, and a PNG in
//! the yarn colours with `--png`), how its picks were driven, and every
//! liberty the file takes with the format. A file that has no reading is
//! refused with its section and key, and the command exits 1.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use twill_sim::{Drive, import_wif};

#[derive(Args, Debug)]
pub struct WifArgs {
    /// The WIF file (UTF-8, or Latin-1 as older programs write).
    pub file: PathBuf,
    /// Also draw the drawdown to this PNG, a cell per `--cell` pixels, in
    /// the yarn colours (warp colour where the warp is up).
    #[arg(long)]
    pub png: Option<PathBuf>,
    /// Pixels per cell of the PNG.
    #[arg(long, default_value_t = 8)]
    pub cell: u32,
    /// Print at most this many rows and columns of the ASCII drawdown.
    #[arg(long, default_value_t = 64)]
    pub show: usize,
}

/// The file's text: UTF-8, else each byte as its Latin-1 character.
fn text_of(bytes: Vec<u8>) -> (String, bool) {
    match String::from_utf8(bytes) {
        Ok(s) => (s, false),
        Err(e) => (e.into_bytes().iter().map(|&b| b as char).collect(), true),
    }
}

pub fn run(args: WifArgs) -> Result<()> {
    let bytes =
        std::fs::read(&args.file).with_context(|| format!("reading {}", args.file.display()))?;
    let (text, latin1) = text_of(bytes);
    let read =
        import_wif(&text).map_err(|e| anyhow::anyhow!("{}: refused: {e}", args.file.display()))?;
    let d = &read.draft;
    println!(
        "{}: {} ends × {} picks, {} ({} warnings)",
        args.file.display(),
        d.ends(),
        d.picks(),
        match read.drive {
            Drive::Treadling => "tie-up and treadling",
            Drive::Liftplan => "liftplan",
        },
        read.warnings.len() + usize::from(latin1)
    );
    if latin1 {
        println!("warning: not UTF-8: read as Latin-1");
    }
    for w in &read.warnings {
        println!("warning: {w}");
    }
    println!("drawdown (# warp up, . weft up), pick 1 first:");
    for t in 0..d.picks().min(args.show) {
        let row: String = (0..d.ends().min(args.show))
            .map(|s| if d.get(s as i64, t as i64) { '#' } else { '.' })
            .collect();
        println!("{row}");
    }
    if d.ends() > args.show || d.picks() > args.show {
        println!("(the first {} of each shown; --show N for more)", args.show);
    }
    if let Some(path) = &args.png {
        write_png(d, args.cell.clamp(1, 64), path)?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

fn write_png(d: &twill_sim::Draft, cell: u32, path: &std::path::Path) -> Result<()> {
    let (w, h) = (d.ends() as u32 * cell, d.picks() as u32 * cell);
    let mut rgb = vec![0u8; (w * h * 3) as usize];
    for y in 0..h {
        for x in 0..w {
            let (s, t) = ((x / cell) as usize, (y / cell) as usize);
            let c = if d.get(s as i64, t as i64) {
                d.warp_colour(s)
            } else {
                d.weft_colour(t)
            };
            let i = ((y * w + x) * 3) as usize;
            rgb[i..i + 3].copy_from_slice(&c.0);
        }
    }
    let file =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), w, h);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.write_header()?.write_image_data(&rgb)?;
    Ok(())
}
