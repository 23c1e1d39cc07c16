//! `twill body`: read a body file (GLB/glTF or OBJ) as the server would,
//! repair it, build its collider (BVH and distance grid) and print what
//! that cost; or write twill's own mannequin (`--mannequin --out F`).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use twill_sim::body::{Body, BodyMesh, DEFAULT_CELL_M, Skin, mannequin};

#[derive(Args)]
pub struct BodyArgs {
    /// The body file (.glb, .gltf with its buffers in a GLB, or .obj), metres, y up.
    #[arg(required_unless_present = "mannequin")]
    pub file: Option<PathBuf>,
    /// Take twill's own mannequin instead of a file.
    #[arg(long, conflicts_with = "file")]
    pub mannequin: bool,
    /// The mannequin's meshing cell, m (8 mm: ~68k triangles).
    #[arg(long, default_value_t = mannequin::CELL_M)]
    pub mannequin_cell_m: f32,
    /// The distance grid's cell, m.
    #[arg(long, default_value_t = DEFAULT_CELL_M)]
    pub cell_m: f32,
    /// Write the (repaired) body as .glb or .obj.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// One JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: BodyArgs) -> Result<()> {
    let t0 = Instant::now();
    let (mesh, warnings, source, skin) = if args.mannequin {
        let mesh = mannequin::mesh(args.mannequin_cell_m)?;
        let skin = mannequin::skin(&mesh)?;
        (mesh, Vec::new(), "mannequin".to_owned(), Some(skin))
    } else {
        let path = args.file.as_ref().expect("clap requires a file");
        let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
        let (mesh, repairs, format, skin) = twill_server::body::read_skinned_body(&bytes)
            .with_context(|| format!("{}", path.display()))?;
        (
            mesh,
            repairs.warnings(),
            format!("{} ({})", path.display(), format.name()),
            skin,
        )
    };
    let joints: Vec<&str> = (skin.iter())
        .flat_map(|s| s.joints.iter().map(|j| j.name.as_str()))
        .collect();
    let read_s = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let body = Body::new("body", mesh, args.cell_m)?;
    let build_s = t1.elapsed().as_secs_f64();
    let mesh = body.mesh();
    let (lo, hi) = mesh.bounds();
    let field = body.field();
    if args.json {
        println!(
            "{}",
            serde_json::json!({
                "source": source,
                "vertices": mesh.positions.len(),
                "triangles": mesh.triangles.len(),
                "volume_m3": mesh.volume(),
                "bounds_m": [lo.to_array(), hi.to_array()],
                "warnings": warnings,
                "joints": joints,
                "cell_m": field.cell,
                "grid": field.dims.to_array(),
                "exact_samples": field.exact_samples,
                "bytes": body.bytes(),
                "read_s": read_s,
                "build_s": build_s,
            })
        );
    } else {
        println!(
            "{source}: {} vertices, {} triangles, {:.4} m³",
            mesh.positions.len(),
            mesh.triangles.len(),
            mesh.volume()
        );
        println!("  bounds {lo:.3} .. {hi:.3} m");
        if !joints.is_empty() {
            println!("  skin of {} joints: {}", joints.len(), joints.join(", "));
        }
        for w in &warnings {
            println!("  repaired: {w}");
        }
        println!(
            "  distance grid {}×{}×{} at {:.1} mm ({} exact samples), {:.1} MiB in all; read {read_s:.2} s, built {build_s:.2} s",
            field.dims.x,
            field.dims.y,
            field.dims.z,
            field.cell * 1e3,
            field.exact_samples,
            body.bytes() as f64 / (1 << 20) as f64
        );
    }
    if let Some(out) = &args.out {
        write(mesh, skin.as_ref(), out)?;
    }
    Ok(())
}

/// twill's mannequin meshed at `cell_m`, skinned, as GLB bytes.
pub fn mannequin_glb(cell_m: f32) -> Result<Vec<u8>> {
    let mesh = mannequin::mesh(cell_m)?;
    twill_server::gltf_out::skinned_body_glb(&mesh, &mannequin::skin(&mesh)?)
}

/// `mesh` as a .glb (the exporter's writer: normals, a skin tone; its
/// skin, where it has one) or .obj (the mesh alone).
fn write(mesh: &BodyMesh, skin: Option<&Skin>, out: &std::path::Path) -> Result<()> {
    let bytes = match (out.extension().and_then(|e| e.to_str()), skin) {
        (Some("glb"), Some(skin)) => twill_server::gltf_out::skinned_body_glb(mesh, skin)?,
        (Some("glb"), None) => twill_server::gltf_out::body_glb(mesh)?,
        (Some("obj"), _) => {
            super::export::obj(&twill_server::gltf_out::body_geometry(mesh)).into_bytes()
        }
        _ => bail!("{}: write .glb or .obj", out.display()),
    };
    std::fs::write(out, bytes).with_context(|| format!("writing {}", out.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_mannequin_round_trips_through_glb_and_obj() {
        let mesh = mannequin::mesh(12e-3).unwrap();
        let skin = mannequin::skin(&mesh).unwrap();
        for ext in ["glb", "obj"] {
            let path =
                std::env::temp_dir().join(format!("twill-mannequin-{}.{ext}", std::process::id()));
            write(&mesh, Some(&skin), &path).unwrap();
            let (back, repairs, _, read_skin) =
                twill_server::body::read_skinned_body(&std::fs::read(&path).unwrap()).unwrap();
            std::fs::remove_file(&path).ok();
            assert_eq!(back.triangles.len(), mesh.triangles.len(), "{ext}");
            assert_eq!(repairs, Default::default(), "{ext}");
            assert!(
                (back.volume() - mesh.volume()).abs() < 1e-6 * mesh.volume(),
                "{ext}"
            );
            if ext == "obj" {
                assert!(read_skin.is_none(), "OBJ has no skin");
                continue;
            }
            // The GLB keeps the skin: the mesh to the bit, and a raised
            // arm poses alike (to rounding) from the file's skin.
            assert_eq!(back, mesh);
            let read_skin = read_skin.expect("the GLB's skin");
            let names = |s: &Skin| s.joints.iter().map(|j| j.name.clone()).collect::<Vec<_>>();
            assert_eq!(names(&read_skin), names(&skin));
            let raise = |s: &Skin| {
                let arm = s.joint("upper_arm.L").unwrap();
                s.pose(&[(arm, glam::Quat::from_rotation_z(1.2))])
            };
            let (a, b) = (raise(&skin), raise(&read_skin));
            let moved = a
                .iter()
                .zip(&mesh.positions)
                .filter(|(p, q)| p.distance(**q) > 0.05);
            assert!(moved.count() > 500, "the arm moved");
            let worst = a
                .iter()
                .zip(&b)
                .map(|(p, q)| p.distance(*q))
                .fold(0.0, f32::max);
            assert!(worst < 1e-5, "posed from the file {worst} m off");
        }
    }
}
