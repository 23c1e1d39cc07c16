//! `twill lab --plot DIR`: one SVG per result, the measured curve with the
//! target beside the strip's settled centre line (plotters' SVG backend;
//! text is left to the viewer's fonts).

use std::path::{Path, PathBuf};

use anyhow::{Result, anyhow};
use plotters::prelude::*;
use twill_sim::lab::{CANTILEVER_ANGLE_DEG, EMT_LOAD_N_PER_M, LabResult};

/// Writes `r`'s picture under `dir`; returns its path.
pub fn plot(dir: &Path, r: &LabResult) -> Result<PathBuf> {
    std::fs::create_dir_all(dir)?;
    let path = dir.join(format!(
        "{}-{}-{}-{}mm.svg",
        r.test, r.preset, r.direction, r.spacing_mm
    ));
    {
        let root = SVGBackend::new(&path, (960, 380)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let (left, right) = root.split_horizontally(480);
        curve(&left, r)?;
        shape(&right, r)?;
        root.present().map_err(err)?;
    }
    Ok(path)
}

fn err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("plotting: {e:?}")
}

/// Bounds of `points` (and any extra values), padded 5 %.
fn span(values: impl Iterator<Item = f32>) -> std::ops::Range<f32> {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return 0.0..1.0;
    }
    let pad = ((hi - lo) * 0.05).max(1e-6);
    (lo - pad)..(hi + pad)
}

fn curve(area: &DrawingArea<SVGBackend, plotters::coord::Shift>, r: &LabResult) -> Result<()> {
    // The target in the curve's own axes: a load line, an angle line.
    let line = match r.test {
        "tensile" => Some(EMT_LOAD_N_PER_M),
        "cantilever" => Some(CANTILEVER_ANGLE_DEG),
        _ => None,
    };
    let xs = span(r.curve.iter().map(|c| c[0]));
    let ys = span(r.curve.iter().map(|c| c[1]).chain(line));
    let measured = r
        .measured
        .map_or("—".to_owned(), |m| format!("{m:.3} {}", r.unit));
    let target = r
        .target
        .map_or("—".to_owned(), |t| format!("{t:.3} {}", r.unit));
    let title = format!(
        "{} {} {} {} mm: {measured} (target {target})",
        r.test, r.preset, r.direction, r.spacing_mm
    );
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 14))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(64)
        .build_cartesian_2d(xs.clone(), ys)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(r.curve_axes[0])
        .y_desc(r.curve_axes[1])
        .draw()
        .map_err(err)?;
    chart
        .draw_series(LineSeries::new(r.curve.iter().map(|c| (c[0], c[1])), &BLUE))
        .map_err(err)?;
    chart
        .draw_series(
            r.curve
                .iter()
                .map(|c| Circle::new((c[0], c[1]), 2, BLUE.filled())),
        )
        .map_err(err)?;
    if let Some(y) = line {
        chart
            .draw_series(LineSeries::new([(xs.start, y), (xs.end, y)], &RED))
            .map_err(err)?;
    }
    Ok(())
}

fn shape(area: &DrawingArea<SVGBackend, plotters::coord::Shift>, r: &LabResult) -> Result<()> {
    let cm = |v: f32| 100.0 * v;
    // One scale on both axes (the plot is about 4:3), so the shape is true.
    let (xs, ys) = (
        span(r.shape.iter().map(|p| cm(p[0]))),
        span(r.shape.iter().map(|p| cm(p[1]))),
    );
    let size = (xs.end - xs.start).max((ys.end - ys.start) / 0.75);
    let mid = |r: &std::ops::Range<f32>| 0.5 * (r.start + r.end);
    let (xm, ym) = (mid(&xs), mid(&ys));
    let xs = (xm - 0.5 * size)..(xm + 0.5 * size);
    let ys = (ym - 0.375 * size)..(ym + 0.375 * size);
    let mut chart = ChartBuilder::on(area)
        .caption("settled centre line (cm)", ("sans-serif", 14))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(48)
        .build_cartesian_2d(xs, ys)
        .map_err(err)?;
    chart.configure_mesh().draw().map_err(err)?;
    chart
        .draw_series(LineSeries::new(
            r.shape.iter().map(|p| (cm(p[0]), cm(p[1]))),
            &BLACK,
        ))
        .map_err(err)?;
    Ok(())
}
