//! The demo curtain (cotton plain weave, 5 mm weave points, hung by its top
//! edge in the demo's gusting 1.5 m/s breeze) for 8 simulated seconds:
//! links torn and peak strains, per size and strain-limiting iterations.
//! `cargo run --release -p twill-sim --example curtain_tears -- 128 4,8`;
//! `… -- drop 0.8` drops the drape scenario's sheet from 0.8 m instead.
use glam::Vec3;
use twill_sim::*;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("drop") {
        return drop(args.get(2).and_then(|a| a.parse().ok()).unwrap_or(0.8));
    }
    let size: usize = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(128);
    let iterations: Vec<u32> = args.get(2).map_or(vec![4], |a| {
        a.split(',').filter_map(|x| x.parse().ok()).collect()
    });
    let scene = Scene {
        wind: Wind::demo_breeze(),
        colliders: Vec::new(),
        motions: Vec::new(),
        poses: Vec::new(),
    };
    for it in iterations {
        let spec = FabricSpec::panel(&preset("cotton-plain").unwrap(), size, size, 5e-3)
            .with_placement(Placement::hanging(Vec3::new(-0.16, 1.5, 0.0)));
        let params = SimParams {
            strain_iterations: it,
            ..SimParams::default()
        };
        let mut s = CpuSolver::new(spec, Model::Pair, params).unwrap();
        s.pin_edge(Edge::First).unwrap();
        let mut peak = [0.0f32; 2];
        let mut first_tear = None;
        let t0 = std::time::Instant::now();
        for tick in 0..480 {
            let r = s.tick(&scene);
            peak[0] = peak[0].max(r.max_strain[0]);
            peak[1] = peak[1].max(r.max_strain[1]);
            if first_tear.is_none() && !r.torn.is_empty() {
                first_tear = Some((tick, r.torn[0]));
            }
        }
        let broken = s.connectivity().broken();
        let weft = broken.iter().filter(|l| l.dir == LinkDir::Weft).count();
        println!(
            "{size}² iterations {it}: {} links torn ({weft} weft), peak strain weft {:.3} warp {:.3}, first tear {first_tear:?}, {:.1} s",
            broken.len(),
            peak[0],
            peak[1],
            t0.elapsed().as_secs_f64()
        );
    }
}

/// `-- drop HEIGHT`: the drape scenario's 64² cotton sheet falling flat
/// from HEIGHT m onto a 12 cm sphere on the floor, 3 s: links torn.
fn drop(height: f32) {
    let spec = FabricSpec::panel(&preset("cotton-plain").unwrap(), 64, 64, 5e-3)
        .with_placement(Placement::flat(Vec3::new(-0.1575, height, 0.1575)));
    let mut s = CpuSolver::new(spec, Model::Pair, SimParams::default()).unwrap();
    let sphere = Collider {
        shape: Shape::Sphere {
            center: Vec3::new(0.0, 0.12, 0.0),
            radius: 0.12,
        },
        thickness_m: 1e-3,
        friction: 0.6,
    };
    let floor = Collider {
        shape: Shape::Plane {
            point: Vec3::ZERO,
            normal: Vec3::Y,
        },
        thickness_m: 1e-3,
        friction: 0.8,
    };
    let scene = Scene {
        wind: Wind::default(),
        colliders: vec![sphere, floor],
        motions: Vec::new(),
        poses: Vec::new(),
    };
    let mut peak = [0.0f32; 2];
    for _ in 0..180 {
        let r = s.tick(&scene);
        peak[0] = peak[0].max(r.max_strain[0]);
        peak[1] = peak[1].max(r.max_strain[1]);
    }
    println!(
        "64² dropped from {height} m onto the sphere: {} links torn, peak strain weft {:.3} warp {:.3}",
        s.connectivity().broken().len(),
        peak[0],
        peak[1]
    );
}
