//! Profile a kept tessellation's refresh: `cargo run --release -p twill-sim
//! --example tess_profile -- [panel|yarn|ribbon|fiber] [size] [frames]`.
use glam::Vec3;
use twill_sim::tessellate::{FabricView, Options, Patch, Region, Scale, Tessellation, YarnStyle};
use twill_sim::*;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let what = args.get(1).map_or("yarn", |s| s.as_str());
    let size: usize = args.get(2).map_or(256, |s| s.parse().unwrap());
    let frames: usize = args.get(3).map_or(50, |s| s.parse().unwrap());
    let spec = FabricSpec::panel(&preset("cotton-plain").unwrap(), size, size, 4e-3);
    let mut solver = CpuSolver::new(spec, Model::Pair, SimParams::default()).unwrap();
    solver.pin(Pin::at(0, 0)).unwrap();
    solver.pin(Pin::at(size - 1, 0)).unwrap();
    for _ in 0..10 {
        solver.tick(&Scene::default());
    }
    let p = solver.particles();
    let fabric = FabricView::of(&solver, &p);
    let (scale, style) = match what {
        "panel" => (Scale::Panel, YarnStyle::Tube),
        "ribbon" => (
            Scale::Yarn,
            YarnStyle::Ribbon {
                eye: Vec3::new(0.5, 0.5, 1.0),
            },
        ),
        "fiber" => (Scale::Fiber, YarnStyle::Tube),
        _ => (Scale::Yarn, YarnStyle::Tube),
    };
    let options = Options {
        yarn_style: style,
        ..Options::default()
    };
    let patches = [Patch {
        region: Region::whole(&p),
        scale,
        distance: 0.0,
    }];
    let build = std::env::var_os("BUILD").is_some();
    let mut kept = Tessellation::new(&fabric, &patches, &options);
    let start = std::time::Instant::now();
    for _ in 0..frames {
        if build {
            kept = Tessellation::new(&fabric, &patches, &options);
        } else {
            kept.update(&fabric, &patches, &options);
        }
    }
    let ms = 1e3 * start.elapsed().as_secs_f64() / frames as f64;
    println!(
        "{what} {size}²: {ms:.2} ms/frame, {} vertices",
        kept.geometry().vertex_count()
    );
}
