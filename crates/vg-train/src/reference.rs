//! What a run remembers of what it learnt from: the reference motion (a copy in the run folder
//! and its sha256), the hand and the environment settings, recorded in the run folder and in
//! `policy.json` itself, so that evaluation plays a policy on its own reference by default and
//! refuses another one unless asked.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use vg_env::EnvConfig;
use vg_filter::Motion;
use vg_filter::reference::ReferenceFile;

/// The copy of the reference motion in a run folder.
pub const REFERENCE_FILE: &str = "reference.json";
/// The resolved hand spec in a run folder.
pub const HAND_FILE: &str = "hand.toml";

/// The first 12 hex digits of a digest, for messages.
pub fn short(digest: &str) -> &str {
    &digest[..digest.len().min(12)]
}

/// A reference motion file: where it was read, its bytes' sha256 and the motion.
#[derive(Debug, Clone)]
pub struct Reference {
    /// Where it was read.
    pub path: PathBuf,
    /// sha256 of the file's bytes.
    pub sha256: String,
    /// The file's bytes (copied verbatim into a run folder).
    pub bytes: Vec<u8>,
    /// The motion.
    pub motion: Motion,
    /// Its variants adapted to object sizes (`vgrasp adapt --sizes`; usually none): the
    /// environment blends them for each episode's object ([`vg_env::GraspEnv::with_size_variants`]).
    pub sizes: Vec<vg_env::SizeVariant>,
    /// How the file was made (its `provenance`: the input, and what the recording gave beside
    /// the angles, such as `hand_fit` and `input.details.object_track`).
    pub provenance: serde_json::Value,
}

impl Reference {
    /// Reads a reference motion file (`vgrasp reconstruct`'s output).
    pub fn read(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path)
            .with_context(|| format!("{}: cannot read the reference motion", path.display()))?;
        Self::from_bytes(path.to_path_buf(), bytes)
    }

    /// A reference file's `bytes`, named `path` in messages.
    pub fn from_bytes(path: PathBuf, bytes: Vec<u8>) -> Result<Self> {
        let text = std::str::from_utf8(&bytes)
            .with_context(|| format!("{}: not UTF-8 text", path.display()))?;
        let file = ReferenceFile::parse(text, &path)?;
        let motion = file.motion(&path)?;
        let sizes = file
            .size_variants(&path)?
            .into_iter()
            .enumerate()
            .map(|(i, (object, size, motion))| {
                let kind: vg_env::ObjectKind = object
                    .parse()
                    .ok()
                    .filter(|k| *k != vg_env::ObjectKind::Mesh)
                    .with_context(|| {
                        format!(
                            "{}: sizes[{i}].object: {object:?} is not a primitive shape (expected \
                             sphere, cube or cylinder)",
                            path.display()
                        )
                    })?;
                Ok(vg_env::SizeVariant { kind, size, motion })
            })
            .collect::<Result<_>>()?;
        Ok(Reference {
            sizes,
            sha256: crate::util::sha256_hex(&bytes),
            path,
            bytes,
            motion,
            provenance: file.provenance,
        })
    }

    /// A motion made in code, as the reference file [`ReferenceFile::new`] writes for it
    /// (stage `stage`), named `name` in messages; its digest is that file's.
    pub fn from_motion(motion: &Motion, name: &str, stage: &str) -> Result<Self> {
        let file = ReferenceFile::new(motion, stage, serde_json::json!({ "made-by": name }));
        Self::from_bytes(PathBuf::from(name), file.to_json().into_bytes())
    }

    /// The bundled reference motion ([`crate::bundled::REFERENCE_JSON`]).
    pub fn bundled() -> Result<Self> {
        crate::bundled::reference()
    }

    /// `path`, or the bundled reference when `None`.
    pub fn read_or_bundled(path: Option<&Path>) -> Result<Self> {
        match path {
            Some(p) => Self::read(p),
            None => Self::bundled(),
        }
    }

    /// The object the recorded grasp held, placed for the hand `spec`: for `object.centre`
    /// (`vgrasp train --object-at recorded`) and, with its mesh, the object itself
    /// (`--object-from-track`). The reference records, in the recorded hand's palm frame at the
    /// grasp (`vgrasp reconstruct --object-track`: origin at the wrist, `Y` toward the middle
    /// knuckle, `Z` palmar), the track's origin and rotation, the fingertips, that hand's wrist
    /// to middle knuckle length and the mesh beside the track. The scene is scaled by the model
    /// hand's length over the recorded one and put at the model's wrist (the middle of its palm
    /// box's proximal edge); the object is scaled with it, so the grasp keeps its proportions.
    /// An error when the reference records no object.
    pub fn recorded_object(&self, spec: &vg_hand::HandSpec) -> Result<RecordedObject> {
        let track = &self.provenance["input"]["details"]["object_track"];
        let vec3 = |v: &serde_json::Value| -> Option<[f64; 3]> {
            let a: Vec<f64> = v
                .as_array()?
                .iter()
                .filter_map(serde_json::Value::as_f64)
                .collect();
            (a.len() == 3).then(|| [a[0], a[1], a[2]])
        };
        let (Some(origin), Some(len)) = (
            vec3(&track["object_in_palm_m"]),
            track["palm_length_m"].as_f64(),
        ) else {
            bail!(
                "{}: the reference records no object (reconstruct it with --object-track to place one where the recording held it)",
                self.path.display()
            );
        };
        anyhow::ensure!(
            len > 0.0,
            "{}: provenance.input.details.object_track.palm_length_m must be positive",
            self.path.display()
        );
        let rows: Vec<[f64; 3]> = track["object_rotation_in_palm"]
            .as_array()
            .map(|r| r.iter().filter_map(vec3).collect())
            .unwrap_or_default();
        let rotation = (rows.len() == 3).then(|| [rows[0], rows[1], rows[2]]);
        let wrist = [0.0, -spec.palm.half_extents[1], 0.0];
        let k = spec.middle.knuckle;
        let model =
            ((k[0] - wrist[0]).powi(2) + (k[1] - wrist[1]).powi(2) + (k[2] - wrist[2]).powi(2))
                .sqrt();
        Ok(RecordedObject {
            origin,
            rotation,
            fingertips: track["fingertips_in_palm_m"]
                .as_array()
                .map(|a| a.iter().filter_map(vec3).collect())
                .unwrap_or_default(),
            mesh: track["mesh"].as_str().map(PathBuf::from),
            metres_per_unit: track["metres_per_unit"].as_f64().unwrap_or(1.0),
            mirrored_x: track["mirrored_x"].as_bool().unwrap_or(false),
            scale: model / len,
            wrist,
        })
    }
}

/// Where [`place_recorded_object`] put the object.
#[derive(Debug, Clone, PartialEq)]
pub struct PlacedObject {
    /// The object's centre, the model's palm frame, m (`object.centre`).
    pub centre: [f64; 3],
    /// The recorded scene's scale to the model hand.
    pub scale: f64,
    /// With the recorded mesh, the recorded fingertips' distances from its surface as placed,
    /// m (thumb first): a check of the recorded pose.
    pub tip_distances: Option<Vec<f64>>,
}

/// Puts the object of `env` where the reference's recorded grasp held it, for the hand `spec`
/// (`vgrasp train --object-at recorded`); with `use_mesh`, the object becomes the recorded mesh
/// at its recorded rotation (`--object-from-track`). An error when the reference records no
/// object, or, with `use_mesh`, no mesh or rotation.
pub fn place_recorded_object(
    env: &mut EnvConfig,
    reference: &Reference,
    spec: &vg_hand::HandSpec,
    use_mesh: bool,
) -> Result<PlacedObject> {
    let rec = reference.recorded_object(spec)?;
    let base = env.object.mesh.clone().unwrap_or_default();
    let settings = rec.mesh_settings(&base);
    if use_mesh {
        let m = settings.clone().with_context(|| {
            format!(
                "{}: --object-from-track needs the object's mesh beside its track and its rotation (reconstruct again with --object-track; ManipNet's takes have <object>.obj)",
                reference.path.display()
            )
        })?;
        env.object.mesh = Some(m);
        env.object.kinds = vec![vg_env::ObjectKind::Mesh];
    }
    let loaded = match &settings {
        Some(s) => Some(vg_mesh::ObjectMesh::load(s)?),
        None => None,
    };
    let centre = rec.centre(loaded.as_ref().map(|m| m.file_com));
    env.object.centre = Some(centre);
    env.validate()?;
    let tip_distances = loaded.map(|m| {
        rec.fingertips
            .iter()
            .map(|t| {
                let t = rec.to_model(*t);
                m.surface
                    .distance_to([t[0] - centre[0], t[1] - centre[1], t[2] - centre[2]])
            })
            .collect()
    });
    Ok(PlacedObject {
        centre,
        scale: rec.scale,
        tip_distances,
    })
}

/// The object of a recorded grasp ([`Reference::recorded_object`]).
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedObject {
    /// The track's origin in the recorded palm frame, m.
    pub origin: [f64; 3],
    /// The track's rotation in the recorded palm frame (row-major), when recorded.
    pub rotation: Option<[[f64; 3]; 3]>,
    /// The recorded fingertips in that frame, m.
    pub fingertips: Vec<[f64; 3]>,
    /// The mesh beside the track, if there was one.
    pub mesh: Option<PathBuf>,
    /// The track's and its mesh's metres per unit.
    pub metres_per_unit: f64,
    /// The recording's x was negated (a left-handed file): so is the mesh's.
    pub mirrored_x: bool,
    /// The model hand's size over the recorded hand's.
    pub scale: f64,
    /// The model's wrist in its palm frame, m.
    pub wrist: [f64; 3],
}

impl RecordedObject {
    /// A point of the recorded palm frame in the model's palm frame.
    pub fn to_model(&self, p: [f64; 3]) -> [f64; 3] {
        std::array::from_fn(|i| self.wrist[i] + self.scale * p[i])
    }

    /// The model palm frame's point where the object's centre goes: that of the mesh
    /// (`file_com`, in the mirrored file's units, from [`vg_mesh::ObjectMesh::file_com`]) through
    /// the recorded pose, or the track's origin without one.
    pub fn centre(&self, file_com: Option<[f64; 3]>) -> [f64; 3] {
        let p = match (file_com, self.rotation) {
            (Some(c), Some(r)) => {
                let c = c.map(|v| v * self.metres_per_unit);
                std::array::from_fn(|i| {
                    self.origin[i] + (0..3).map(|k| r[i][k] * c[k]).sum::<f64>()
                })
            }
            _ => self.origin,
        };
        self.to_model(p)
    }

    /// The mesh settings that put the recorded mesh in the model's palm frame at its recorded
    /// rotation and the scene's scale (`None` without a mesh or rotation).
    pub fn mesh_settings(&self, base: &vg_mesh::MeshSettings) -> Option<vg_mesh::MeshSettings> {
        let (path, r) = (self.mesh.clone()?, self.rotation?);
        let m = nalgebra::Matrix3::from_row_slice(&r.concat());
        let q = nalgebra::UnitQuaternion::from_matrix(&m);
        let (x, y, z) = q.euler_angles();
        Some(vg_mesh::MeshSettings {
            path,
            scale: self.metres_per_unit * self.scale,
            orientation: [x.to_degrees(), y.to_degrees(), z.to_degrees()],
            mirror_x: self.mirrored_x,
            ..base.clone()
        })
    }
}
/// What `policy.json` records of its training (the checkpoint's `metadata`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct PolicyMeta {
    /// sha256 of the reference motion file it was trained on.
    pub reference_sha256: String,
    /// Where that file was read at training time (informative).
    pub reference_source: String,
    /// The hand (normal, long, short, irregular or a spec TOML path).
    pub hand: String,
    /// The environment settings it was trained in.
    pub env: EnvConfig,
}

impl PolicyMeta {
    /// As the checkpoint's metadata value.
    pub fn to_value(&self) -> Result<serde_json::Value> {
        Ok(serde_json::to_value(self)?)
    }

    /// Reads it back from a loaded policy; `None` for a policy file written before policies
    /// carried it.
    #[cfg(feature = "ppo")]
    pub fn of(policy: &vg_ppo::Policy, path: &Path) -> Result<Option<Self>> {
        Self::from_metadata(policy.metadata(), path)
    }

    /// Reads it back from a checkpoint's metadata value (`path` names the file in errors).
    pub fn from_metadata(
        metadata: Option<&serde_json::Value>,
        path: &Path,
    ) -> Result<Option<Self>> {
        metadata
            .map(|v| {
                serde_json::from_value(v.clone())
                    .with_context(|| format!("{}: its metadata is not vgrasp's", path.display()))
            })
            .transpose()
    }
}

/// The reference an episode is played on, and how it relates to the policy's.
#[derive(Debug, Clone)]
pub struct ChosenReference {
    /// The reference.
    pub reference: Reference,
    /// It differs from the one the policy was trained on (`--allow-other-reference`).
    pub other: bool,
}

/// Picks the reference to play a policy on. `given` (`--reference`) must be the one the policy
/// was trained on (same sha256) unless `allow_other`; without it the policy's own reference is
/// used: the run folder's copy, or the bundled one when the policy was trained on that. A policy
/// that records no reference (written before policies did) plays on `given` or the bundled one.
pub fn choose_reference(
    policy_path: &Path,
    meta: Option<&PolicyMeta>,
    run_copy: Option<&Path>,
    given: Option<&Path>,
    allow_other: bool,
) -> Result<ChosenReference> {
    let expected = meta.map(|m| m.reference_sha256.as_str());
    if let Some(p) = given {
        let r = Reference::read(p)?;
        let other = expected.is_some_and(|d| d != r.sha256);
        if other && !allow_other {
            let d = expected.unwrap_or_default();
            bail!(
                "{}: sha256 {} differs from the reference {} was trained on (sha256 {}{}); give --allow-other-reference to play it on this one anyway",
                p.display(),
                short(&r.sha256),
                policy_path.display(),
                short(d),
                run_copy.map_or(String::new(), |c| format!(", copied to {}", c.display()))
            );
        }
        return Ok(ChosenReference {
            reference: r,
            other,
        });
    }
    if let Some(copy) = run_copy.filter(|c| c.is_file()) {
        let r = Reference::read(copy)?;
        if let Some(d) = expected
            && d != r.sha256
        {
            bail!(
                "{}: sha256 {} is not the reference {} was trained on (sha256 {}): the copy was changed after training",
                copy.display(),
                short(&r.sha256),
                policy_path.display(),
                short(d)
            );
        }
        return Ok(ChosenReference {
            reference: r,
            other: false,
        });
    }
    let bundled = Reference::bundled()?;
    match expected {
        Some(d) if d != bundled.sha256 => bail!(
            "{} was trained on a reference with sha256 {} ({}), which is not at hand: give it with --reference",
            policy_path.display(),
            short(d),
            meta.map_or("", |m| m.reference_source.as_str())
        ),
        Some(_) => Ok(ChosenReference {
            reference: bundled,
            other: false,
        }),
        None => {
            log::warn!(
                "{}: records no reference motion (written before policies did); playing it on the bundled {}",
                policy_path.display(),
                bundled.path.display()
            );
            Ok(ChosenReference {
                reference: bundled,
                other: false,
            })
        }
    }
}
