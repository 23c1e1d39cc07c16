//! Hang a 64² panel and print how it settles.
//! `cargo run --release -p twill-sim --example hang [preset] [model] [edge|corners] [iterations] [notear]`
use glam::Vec3;
use twill_sim::*;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let name = args.get(1).map_or("cotton-plain", |s| s.as_str());
    let model = if args.get(2).is_some_and(|m| m == "single") { Model::Single } else { Model::Pair };
    let edge = args.get(3).is_some_and(|m| m == "edge");
    let iters: u32 = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(4);
    let p = preset(name).expect("unknown preset");
    let mut spec = FabricSpec::panel(&p, 64, 64, 4e-3).with_placement(Placement::hanging(Vec3::new(0.0, 1.0, 0.0)));
    if args.get(5).is_some_and(|m| m == "notear") {
        spec.material.weft.tear_strain = f32::INFINITY;
        spec.material.warp.tear_strain = f32::INFINITY;
    }
    let eps: f32 = std::env::var("EPS").ok().and_then(|s| s.parse().ok()).unwrap_or(SimParams::default().strain_limit);
    let omega: f32 = std::env::var("OMEGA").ok().and_then(|s| s.parse().ok()).unwrap_or(1.0);
    let params = SimParams { strain_iterations: iters, strain_limit: eps, strain_relaxation: omega, ..SimParams::default() };
    let mut solver = CpuSolver::new(spec, model, params).unwrap();
    if edge {
        solver.pin_edge(Edge::First).unwrap();
    } else {
        solver.pin(Pin::at(0, 0)).unwrap();
        solver.pin(Pin::at(63, 0)).unwrap();
    }
    let mass = 64.0 * 64.0 * solver.spec().point_mass_kg() as f64;
    for tick in 1..=600 {
        let wind: f32 = std::env::var("WIND").ok().and_then(|s| s.parse().ok()).unwrap_or(0.0);
        let scene = Scene { wind: Wind { velocity: Vec3::new(0.0, 0.0, wind), gust_amplitude: 0.5, gust_frequency_hz: 0.5, turbulence: 0.2, turbulence_scale_m: 0.3 }, colliders: vec![] };
        let r = solver.tick(&scene);
        if tick % 60 == 0 || tick < 4 {
            let p = solver.particles();
            println!(
                "t={:.2}s rms_v={:.4} m/s strain={:.3?} torn={} restored={} bottom-centre={:.4}",
                r.time_s, (2.0 * r.kinetic_energy_j / mass).sqrt(), r.max_strain, solver.connectivity().broken().len(), r.restored, p.point(32, 63)
            );
            if tick == 600 || tick == 3 { println!("{}", worst(&p, 4e-3, 4e-3)); }
        }
    }
}

#[allow(dead_code)]
pub fn worst(p: &Particles, ls: f32, lt: f32) -> String {
    let mut out = vec![];
    for (name, arr, ds, dt, rest) in [("weft", &p.weft, 1usize, 0usize, ls), ("warp", if p.warp.is_empty() { &p.weft } else { &p.warp }, 0, 1, lt)] {
        let mut best = (0.0f32, 0, 0);
        for t in 0..p.n - dt {
            for s in 0..p.m - ds {
                let a = arr[t * p.m + s];
                let b = arr[(t + dt) * p.m + s + ds];
                let e = (b - a).length() / rest - 1.0;
                if e > best.0 { best = (e, s, t); }
            }
        }
        let mut over = 0;
        for t in 0..p.n - dt { for s in 0..p.m - ds { let e = (arr[(t + dt) * p.m + s + ds] - arr[t * p.m + s]).length() / rest - 1.0; if e > 0.1 { over += 1; } } }
        let col: Vec<String> = (0..8).map(|t| format!("{:.3}", (arr[(t + dt) * p.m + best.1 + ds] - arr[t * p.m + best.1]).length() / rest - 1.0)).collect();
        let rowv: Vec<String> = (0..20).map(|s| format!("{:.3}", (arr[(best.2 + dt) * p.m + s + ds] - arr[best.2 * p.m + s]).length() / rest - 1.0)).collect();
        out.push(format!("row: {}", rowv.join(" ")));
        out.push(format!("{name} max {:.3} at ({},{}), {over} links over 0.1, column: {}", best.0, best.1, best.2, col.join(" ")));
    }
    out.join("; ")
}
