//! Collision shapes for a mesh: one convex hull when the mesh is convex within a tolerance, else
//! parry3d's VHACD convex decomposition, cached on disk.

use std::path::{Path, PathBuf};

use parry3d::math::Vector;
use parry3d::transformation::vhacd::{VHACD, VHACDParameters};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::TriMesh;

/// How a mesh becomes convex pieces (`[object.mesh.decomposition]` in a run config).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct DecompositionConfig {
    /// A mesh whose convex hull is at most this much larger than its volume (a fraction) is
    /// taken as convex: one hull, no decomposition. Default 0.02.
    pub convex_tolerance: f64,
    /// VHACD's voxel resolution along the longest side. Default 64 (parry3d's).
    pub resolution: u32,
    /// VHACD's largest concavity a part may keep, as a fraction of the mesh's size. Default
    /// 0.01 (parry3d's).
    pub concavity: f64,
    /// At most this many hulls. Default 32: a grasped object's contacts are with a few of them,
    /// and each hull costs the narrow phase.
    pub max_hulls: u32,
}

impl Default for DecompositionConfig {
    fn default() -> Self {
        DecompositionConfig {
            convex_tolerance: 0.02,
            resolution: 64,
            concavity: 0.01,
            max_hulls: 32,
        }
    }
}

impl DecompositionConfig {
    /// Checks the fields, naming the first bad one.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.convex_tolerance.is_finite() && self.convex_tolerance >= 0.0) {
            return Err(format!(
                "decomposition.convex-tolerance: must be >= 0, got {}",
                self.convex_tolerance
            ));
        }
        if !(8..=512).contains(&self.resolution) {
            return Err(format!(
                "decomposition.resolution: must be in 8..=512, got {}",
                self.resolution
            ));
        }
        if !(self.concavity.is_finite() && self.concavity > 0.0) {
            return Err(format!(
                "decomposition.concavity: must be > 0, got {}",
                self.concavity
            ));
        }
        if self.max_hulls == 0 {
            return Err("decomposition.max-hulls: must be at least 1".into());
        }
        Ok(())
    }
}

/// A mesh's collision shape: convex hulls, each a point set, in the mesh's own coordinates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Decomposition {
    /// The hulls' points.
    pub hulls: Vec<Vec<[f64; 3]>>,
    /// The mesh was convex within the tolerance: `hulls` is its one convex hull.
    pub convex: bool,
    /// The mesh's own volume, in its units cubed.
    pub mesh_volume: f64,
    /// The hulls' volumes summed (overlaps count twice), same units.
    pub hull_volume: f64,
}

impl Decomposition {
    /// The hulls' volume against the mesh's, `(hulls − mesh) / mesh`: positive where hulls
    /// bridge concavities or overlap, negative where the voxels missed thin parts.
    pub fn volume_error(&self) -> f64 {
        self.hull_volume / self.mesh_volume - 1.0
    }

    /// Computes the decomposition of a closed `mesh`.
    pub fn compute(mesh: &TriMesh, cfg: &DecompositionConfig) -> Decomposition {
        let (mesh_volume, _) = mesh.volume_and_centroid();
        let hull = convex_hull(&mesh.vertices);
        let hull_only = hull_volume(&hull);
        if mesh_volume > 0.0 && hull_only <= mesh_volume * (1.0 + cfg.convex_tolerance) {
            return Decomposition {
                hulls: vec![hull],
                convex: true,
                mesh_volume,
                hull_volume: hull_only,
            };
        }
        let points: Vec<Vector> = mesh
            .vertices
            .iter()
            .map(|v| Vector::new(v[0] as f32, v[1] as f32, v[2] as f32))
            .collect();
        let params = VHACDParameters {
            resolution: cfg.resolution,
            concavity: cfg.concavity as f32,
            max_convex_hulls: cfg.max_hulls,
            ..VHACDParameters::default()
        };
        let vhacd = VHACD::decompose(&params, &points, &mesh.triangles, true);
        let hulls: Vec<Vec<[f64; 3]>> = vhacd
            .compute_exact_convex_hulls(&points, &mesh.triangles)
            .into_iter()
            .map(|(pts, _)| {
                pts.iter()
                    .map(|p| [f64::from(p.x), f64::from(p.y), f64::from(p.z)])
                    .collect::<Vec<_>>()
            })
            .filter(|h| h.len() >= 4)
            .collect();
        let hull_volume = hulls.iter().map(|h| hull_volume(&convex_hull(h))).sum();
        Decomposition {
            hulls,
            convex: false,
            mesh_volume,
            hull_volume,
        }
    }

    /// [`Decomposition::compute`] through the on-disk cache in `cache` (see [`cache_dir`]),
    /// keyed by the mesh file's sha256 and the settings. A cache entry that cannot be read is
    /// computed again; one that cannot be written is only logged.
    pub fn cached(
        mesh: &TriMesh,
        mesh_sha256: &str,
        cfg: &DecompositionConfig,
        cache: Option<&Path>,
    ) -> Decomposition {
        let key = {
            let mut h = Sha256::new();
            h.update(b"vg-mesh decomposition v1\n");
            h.update(mesh_sha256.as_bytes());
            h.update(serde_json::to_vec(cfg).expect("plain settings serialise"));
            format!("{:x}", h.finalize())
        };
        let file = cache.map(|d| d.join("hulls").join(format!("{key}.json")));
        if let Some(f) = &file
            && let Ok(text) = std::fs::read(f)
        {
            match serde_json::from_slice::<Decomposition>(&text) {
                Ok(d) => return d,
                Err(e) => log::warn!(
                    "{}: unreadable hull cache entry ({e}); recomputing",
                    f.display()
                ),
            }
        }
        let d = Decomposition::compute(mesh, cfg);
        if let Some(f) = &file
            && let Err(e) = write_atomic(f, &serde_json::to_vec(&d).expect("serialisable"))
        {
            log::warn!("{}: could not cache the hulls: {e}", f.display());
        }
        d
    }
}

fn write_atomic(file: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = file.parent().expect("a cache file has a folder");
    std::fs::create_dir_all(dir)?;
    let mut tmp = tempfile::NamedTempFile::new_in(dir)?;
    std::io::Write::write_all(&mut tmp, bytes)?;
    tmp.persist(file).map_err(|e| e.error)?;
    Ok(())
}

/// Where decompositions are cached: `$VGRASP_CACHE_DIR`, else `$XDG_CACHE_HOME/vgrasp`, else
/// `~/.cache/vgrasp`; `None` when none of them is set.
pub fn cache_dir() -> Option<PathBuf> {
    let var = |k: &str| {
        std::env::var_os(k)
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
    };
    var("VGRASP_CACHE_DIR")
        .or_else(|| var("XDG_CACHE_HOME").map(|d| d.join("vgrasp")))
        .or_else(|| var("HOME").map(|d| d.join(".cache").join("vgrasp")))
}

/// The convex hull of points, as its vertices and triangles.
pub(crate) fn convex_hull_mesh(points: &[[f64; 3]]) -> TriMesh {
    let pts: Vec<Vector> = points
        .iter()
        .map(|v| Vector::new(v[0] as f32, v[1] as f32, v[2] as f32))
        .collect();
    let (v, t) = parry3d::transformation::convex_hull(&pts);
    TriMesh {
        vertices: v
            .iter()
            .map(|p| [f64::from(p.x), f64::from(p.y), f64::from(p.z)])
            .collect(),
        triangles: t,
    }
}

fn convex_hull(points: &[[f64; 3]]) -> Vec<[f64; 3]> {
    convex_hull_mesh(points).vertices
}

fn hull_volume(points: &[[f64; 3]]) -> f64 {
    convex_hull_mesh(points).volume_and_centroid().0
}
