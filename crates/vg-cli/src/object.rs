//! `vgrasp object`: what a mesh file becomes as a grasp object.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use clap::Args;
use serde::Serialize;
use vg_env::ObjectKind;
use vg_viz::render::{RenderOptions, Renderer, View};

use crate::learn::MeshArgs;

/// Arguments of `vgrasp object`.
#[derive(Debug, Args)]
pub struct ObjectArgs {
    /// The mesh file (.obj, .stl, .ply, .glb, .gltf).
    pub mesh: PathBuf,
    /// The mesh's options.
    #[command(flatten)]
    pub options: MeshArgs,
    /// Also render a preview PNG: the object where the environment places it at λ = 1, with
    /// the hand at the reference's first frame.
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Draw the collision hulls in the preview instead of the surface.
    #[arg(long)]
    pub show_hulls: bool,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

/// What `vgrasp object` reports.
#[derive(Debug, Serialize)]
struct Report {
    file: String,
    sha256: String,
    vertices: usize,
    triangles: usize,
    closed: bool,
    topology: vg_mesh::Topology,
    hull_stands_in: bool,
    /// In the object frame (palm axes, centre of mass at the origin), m.
    bounds_min_m: [f64; 3],
    bounds_max_m: [f64; 3],
    size_m: f64,
    volume_cm3: f64,
    density_kg_m3: f64,
    mass_kg: f64,
    /// In the file's own coordinates and units.
    centre_of_mass_file: [f64; 3],
    convex: bool,
    hulls: usize,
    hull_volume_error: f64,
    seconds: f64,
}

/// Runs `vgrasp object`.
#[allow(clippy::print_stdout)]
pub fn run(args: &ObjectArgs) -> Result<()> {
    let path = args.mesh.display().to_string();
    anyhow::ensure!(
        vg_env::ObjectConfig::is_mesh_path(&path),
        "{path}: not a mesh file (expected .obj, .stl, .ply, .glb or .gltf)"
    );
    let mut env = vg_train::RunConfig::default().env;
    env.object.use_mesh(&args.mesh);
    args.options.apply(&mut env.object)?;
    let settings = env.object.mesh.clone().expect("a mesh object");
    // the one read of the file: its time is the report's (a cached decomposition is quick)
    let t = Instant::now();
    let m = vg_mesh::ObjectMesh::load(&settings)?;
    let r = Report {
        file: m.path.display().to_string(),
        sha256: m.sha256.clone(),
        vertices: m.surface.vertices.len(),
        triangles: m.surface.triangles.len(),
        closed: m.topology.is_closed(),
        topology: m.topology,
        hull_stands_in: m.hull_stands_in,
        bounds_min_m: m.bounds.0,
        bounds_max_m: m.bounds.1,
        size_m: m.size,
        volume_cm3: m.volume * 1e6,
        density_kg_m3: settings.density,
        mass_kg: m.mass,
        centre_of_mass_file: m.file_com,
        convex: m.convex,
        hulls: m.hulls.len(),
        hull_volume_error: m.volume_error,
        seconds: t.elapsed().as_secs_f64(),
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
    } else {
        let mm = |v: [f64; 3]| v.map(|x| format!("{:.1}", 1e3 * x)).join(", ");
        println!(
            "{} (sha256 {})",
            r.file,
            vg_train::reference::short(&r.sha256)
        );
        println!(
            "  {} vertices, {} triangles; {}",
            r.vertices,
            r.triangles,
            if r.closed {
                "closed".to_string()
            } else {
                format!("not closed ({}): its convex hull stands in", r.topology)
            }
        );
        println!(
            "  size {:.1} mm; bounds about the centre of mass, palm axes: [{}] to [{}] mm",
            1e3 * r.size_m,
            mm(r.bounds_min_m),
            mm(r.bounds_max_m)
        );
        println!(
            "  volume {:.2} cm³, mass {:.1} g at {} kg/m³; centre of mass in the file: [{}]",
            r.volume_cm3,
            1e3 * r.mass_kg,
            r.density_kg_m3,
            r.centre_of_mass_file.map(|x| format!("{x:.4}")).join(", ")
        );
        println!(
            "  collision: {} ({} hull{}), hull volume {:+.1}% of the mesh's; {:.2} s",
            if r.convex {
                "convex within the tolerance"
            } else {
                "convex decomposition (VHACD)"
            },
            r.hulls,
            if r.hulls == 1 { "" } else { "s" },
            100.0 * r.hull_volume_error,
            r.seconds
        );
    }
    if let Some(out) = &args.output {
        let reference = vg_train::Reference::bundled()?;
        let mut genv =
            vg_env::GraspEnv::new(env, vg_train::hand_spec("normal")?, &reference.motion)?;
        genv.set_object(ObjectKind::Mesh, 1.0)?;
        genv.reset(Some(0));
        let scene = genv.scene_state().expect("a scene after reset");
        let opts = RenderOptions {
            width: 640,
            height: 480,
            view: View::ThreeQuarter,
            reference_overlay: false,
            show_hulls: args.show_hulls,
        };
        let written = crate::render::render_png(&mut Renderer::new()?, &scene, &opts, out)?;
        #[allow(clippy::print_stderr)]
        {
            eprintln!("wrote {}", written.path.display());
        }
    }
    Ok(())
}
