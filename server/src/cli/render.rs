//! `twill render`: pictures of one fabric at the three scales, as PNG, drawn
//! on the CPU.
//!
//! The rasteriser is written here rather than taken from a crate: a
//! z-buffered triangle and line rasteriser with Lambert shading is ~100
//! lines, while the crates that draw 3D bring a GPU stack or a scene graph
//! (the wgpu backend, when it lands, can render the same buffers).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::Args;
use glam::{Mat4, Vec3, Vec4};
use twill_sim::tessellate::{Geometry, Scale};
use twill_sim::{
    Collider, CpuSolver, FabricSpec, Model, Placement, Scene, Shape, SimParams, Solver, preset,
};

#[derive(Args, Debug)]
pub struct RenderArgs {
    /// Folder for panel.png, yarn.png and fiber.png.
    #[arg(long, default_value = "docs/pictures")]
    pub out_dir: PathBuf,
    /// Picture width and height in pixels.
    #[arg(long, default_value_t = 640)]
    pub width: u32,
    #[arg(long, default_value_t = 480)]
    pub height: u32,
}

/// A camera looking at `target` from `eye`.
#[derive(Clone, Copy, Debug)]
pub struct Camera {
    pub eye: Vec3,
    pub target: Vec3,
    pub fov_y_rad: f32,
}

/// An RGB picture with a depth buffer.
pub struct Picture {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
    depth: Vec<f32>,
}

const BACKGROUND: [u8; 3] = [236, 238, 242];

impl Picture {
    pub fn new(width: u32, height: u32) -> Picture {
        let n = (width * height) as usize;
        Picture {
            width,
            height,
            rgb: BACKGROUND.repeat(n),
            depth: vec![f32::INFINITY; n],
        }
    }

    /// Fraction of pixels not background.
    pub fn coverage(&self) -> f32 {
        let covered = self.rgb.chunks(3).filter(|p| *p != BACKGROUND).count();
        covered as f32 / (self.width * self.height) as f32
    }

    fn plot(&mut self, x: i32, y: i32, z: f32, colour: [u8; 3]) {
        if x < 0 || y < 0 || x >= self.width as i32 || y >= self.height as i32 {
            return;
        }
        let i = (y as u32 * self.width + x as u32) as usize;
        if z < self.depth[i] {
            self.depth[i] = z;
            self.rgb[i * 3..i * 3 + 3].copy_from_slice(&colour);
        }
    }

    pub fn write_png(&self, path: &Path) -> Result<()> {
        let file =
            std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
        let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), self.width, self.height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header()?;
        writer.write_image_data(&self.rgb)?;
        Ok(())
    }
}

/// Draw triangles (Lambert-lit from a light over the eye's shoulder, both
/// faces) and lines (unlit, one pixel, depth-tested).
pub fn draw(geometry: &Geometry, camera: &Camera, picture: &mut Picture) {
    let (w, h) = (picture.width as f32, picture.height as f32);
    let view = Mat4::look_at_rh(camera.eye, camera.target, Vec3::Y);
    let proj = Mat4::perspective_rh(camera.fov_y_rad, w / h, 1e-3, 100.0);
    let clip = proj * view;
    let to_screen = |p: [f32; 3]| -> Option<Vec3> {
        let c = clip * Vec4::new(p[0], p[1], p[2], 1.0);
        if c.w <= 1e-6 {
            return None;
        }
        let ndc = c.truncate() / c.w;
        Some(Vec3::new(
            (ndc.x * 0.5 + 0.5) * w,
            (0.5 - ndc.y * 0.5) * h,
            ndc.z,
        ))
    };
    let light = (camera.eye - camera.target).normalize() + Vec3::new(0.3, 0.6, 0.2);
    let light = light.normalize();
    let tri = &geometry.triangles;
    let screen: Vec<Option<Vec3>> = tri.positions.iter().map(|&p| to_screen(p)).collect();
    let shade: Vec<[f32; 3]> = tri
        .normals
        .iter()
        .zip(&tri.colors)
        .map(|(n, c)| {
            let lambert = Vec3::from(*n).dot(light).abs();
            let k = 0.35 + 0.65 * lambert;
            [c[0] as f32 * k, c[1] as f32 * k, c[2] as f32 * k]
        })
        .collect();
    for f in tri.indices.chunks(3) {
        let (Some(a), Some(b), Some(c)) = (
            screen[f[0] as usize],
            screen[f[1] as usize],
            screen[f[2] as usize],
        ) else {
            continue;
        };
        let area = (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
        if area.abs() < 1e-12 {
            continue;
        }
        let (x0, x1) = (
            a.x.min(b.x).min(c.x).floor().max(0.0) as i32,
            a.x.max(b.x).max(c.x).ceil().min(w - 1.0) as i32,
        );
        let (y0, y1) = (
            a.y.min(b.y).min(c.y).floor().max(0.0) as i32,
            a.y.max(b.y).max(c.y).ceil().min(h - 1.0) as i32,
        );
        let [sa, sb, sc] = [
            shade[f[0] as usize],
            shade[f[1] as usize],
            shade[f[2] as usize],
        ];
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (px, py) = (x as f32 + 0.5, y as f32 + 0.5);
                // Barycentric weights; inside when all share the area's sign.
                let wa = ((b.x - px) * (c.y - py) - (b.y - py) * (c.x - px)) / area;
                let wb = ((c.x - px) * (a.y - py) - (c.y - py) * (a.x - px)) / area;
                let wc = 1.0 - wa - wb;
                if wa < 0.0 || wb < 0.0 || wc < 0.0 {
                    continue;
                }
                let z = wa * a.z + wb * b.z + wc * c.z;
                let colour = [0, 1, 2]
                    .map(|k| (wa * sa[k] + wb * sb[k] + wc * sc[k]).clamp(0.0, 255.0) as u8);
                picture.plot(x, y, z, colour);
            }
        }
    }
    let lines = &geometry.lines;
    for strip in lines.strip_offsets.windows(2) {
        for i in strip[0] as usize..(strip[1] as usize).saturating_sub(1) {
            let (Some(a), Some(b)) = (
                to_screen(lines.positions[i]),
                to_screen(lines.positions[i + 1]),
            ) else {
                continue;
            };
            let c = lines.colors[i];
            let steps = (b.x - a.x).abs().max((b.y - a.y).abs()).ceil().max(1.0) as i32;
            for k in 0..=steps {
                let u = k as f32 / steps as f32;
                let p = a.lerp(b, u);
                picture.plot(p.x as i32, p.y as i32, p.z, [c[0], c[1], c[2]]);
            }
        }
    }
}

/// The picture fabric: a 24×24 denim twill swatch at its real yarn spacing,
/// settled over a sphere so the weave bends.
pub fn swatch() -> Result<CpuSolver> {
    let denim = preset("denim-twill").context("denim preset")?;
    let mut spec = FabricSpec::from_preset(&denim, 24, 24);
    let half = 0.5 * 23.0 * spec.warp_spacing_m;
    spec.placement = Placement::flat(Vec3::new(-half, 0.0125, half));
    let mut solver = CpuSolver::new(spec, Model::Pair, SimParams::default())?;
    let scene = Scene {
        colliders: vec![Collider::new(Shape::Sphere {
            center: Vec3::ZERO,
            radius: 0.012,
        })],
        ..Scene::default()
    };
    for _ in 0..60 {
        solver.tick(&scene);
    }
    Ok(solver)
}

pub fn run(args: RenderArgs) -> Result<()> {
    std::fs::create_dir_all(&args.out_dir)
        .with_context(|| format!("creating {}", args.out_dir.display()))?;
    let solver = swatch()?;
    let centre = solver.particles().point(12, 12);
    for (name, scale, distance) in [
        ("panel", Scale::Panel, 0.02),
        ("yarn", Scale::Yarn, 0.010),
        ("fiber", Scale::Fiber, 0.005),
    ] {
        let geometry = crate::cli::export::geometry_of(&solver, scale);
        let camera = Camera {
            eye: centre + Vec3::new(0.35, 1.0, 0.6).normalize() * distance,
            target: centre,
            fov_y_rad: 45f32.to_radians(),
        };
        let mut picture = Picture::new(args.width, args.height);
        draw(&geometry, &camera, &mut picture);
        let path = args.out_dir.join(format!("{name}.png"));
        picture.write_png(&path)?;
        println!(
            "wrote {} ({:.0}% covered)",
            path.display(),
            100.0 * picture.coverage()
        );
    }
    Ok(())
}
