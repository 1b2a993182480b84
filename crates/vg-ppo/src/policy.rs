//! The actor-critic: a Gaussian policy with a state-independent log-std, a separate value MLP,
//! and the observation normaliser; and its checkpoint file.

use std::path::{Path, PathBuf};

use rand::RngExt;
use rand_distr::StandardNormal;
use rand_pcg::Pcg64Mcg;
use serde::{Deserialize, Serialize};
use tch::nn::{self, Init};
use tch::{Device, Kind, Tensor};

use crate::normalize::RunningMeanStd;
use crate::{Activation, PpoConfig, PpoError};

/// One fully connected layer, `y = x Wᵀ + b` with `W: [out, in]`.
#[derive(Debug)]
pub(crate) struct Dense {
    w: Tensor,
    b: Tensor,
}

impl Dense {
    fn new(p: &nn::Path<'_>, inp: usize, out: usize, gain: f64, rng: &mut Pcg64Mcg) -> Self {
        let w = p.var("weight", &[out as i64, inp as i64], Init::Const(0.0));
        let b = p.var("bias", &[out as i64], Init::Const(0.0));
        tch::no_grad(|| {
            w.shallow_clone().copy_(&orthogonal(out, inp, gain, rng));
        });
        Self { w, b }
    }

    fn forward(&self, x: &Tensor) -> Tensor {
        x.linear(&self.w, Some(&self.b))
    }
}

/// A `[rows, cols]` matrix with orthonormal rows or columns, times `gain`: PyTorch's
/// `nn.init.orthogonal_` (QR of a standard normal matrix, signs fixed by `diag(R)`), drawn from
/// `rng` rather than libtorch's global generator.
pub(crate) fn orthogonal(rows: usize, cols: usize, gain: f64, rng: &mut Pcg64Mcg) -> Tensor {
    let (r, c) = if rows < cols {
        (cols, rows)
    } else {
        (rows, cols)
    };
    let data: Vec<f64> = (0..r * c).map(|_| rng.sample(StandardNormal)).collect();
    let a = Tensor::from_slice(&data).view([r as i64, c as i64]);
    let (q, rr) = Tensor::linalg_qr(&a, "reduced");
    let q = q * rr.diagonal(0, 0, 1).sign().unsqueeze(0);
    let q = if rows < cols { q.tr() } else { q };
    (q * gain).to_kind(Kind::Float).contiguous()
}

#[derive(Debug)]
struct Mlp {
    layers: Vec<Dense>,
    activation: Activation,
}

impl Mlp {
    /// Hidden layers with gain √2, the output layer with `out_gain` (cleanrl's `layer_init`).
    fn new(
        p: &nn::Path<'_>,
        inp: usize,
        hidden: &[usize],
        out: usize,
        out_gain: f64,
        activation: Activation,
        rng: &mut Pcg64Mcg,
    ) -> Self {
        let mut layers = Vec::with_capacity(hidden.len() + 1);
        let mut width = inp;
        for (k, &h) in hidden.iter().enumerate() {
            layers.push(Dense::new(
                &(p / k),
                width,
                h,
                std::f64::consts::SQRT_2,
                rng,
            ));
            width = h;
        }
        layers.push(Dense::new(&(p / hidden.len()), width, out, out_gain, rng));
        Self { layers, activation }
    }

    /// New handles to the same layer tensors (same parameters, same gradients).
    fn shallow_clone(&self) -> Self {
        Self {
            layers: self
                .layers
                .iter()
                .map(|l| Dense {
                    w: l.w.shallow_clone(),
                    b: l.b.shallow_clone(),
                })
                .collect(),
            activation: self.activation,
        }
    }

    fn forward(&self, x: &Tensor) -> Tensor {
        let last = self.layers.len() - 1;
        let mut h = x.shallow_clone();
        for (k, l) in self.layers.iter().enumerate() {
            h = l.forward(&h);
            if k < last {
                h = match self.activation {
                    Activation::Tanh => h.tanh(),
                    Activation::Sigmoid => h.sigmoid(),
                    Activation::Relu => h.relu(),
                };
            }
        }
        h
    }
}

/// The critic of a [`Policy`] as new handles to its tensors: a thread of its own can evaluate
/// and differentiate it while another works on the actor, since the two share no parameters.
#[derive(Debug)]
pub(crate) struct Critic(Mlp);

impl Critic {
    /// Values `[batch]` for normalised observations `[batch, obs_dim]`.
    pub(crate) fn value(&self, obs: &Tensor) -> Tensor {
        self.0.forward(obs).squeeze_dim(-1)
    }
}

/// The trained artefact: actor mean MLP, state-independent log-std, critic MLP and the
/// observation statistics, for observation size `obs_dim` and action size `action_dim`.
///
/// Parameters (names as in the checkpoint): `actor.{k}.weight|bias`, `actor_log_std`
/// (`[action_dim]`), `critic.{k}.weight|bias`; the last actor layer is initialised with gain
/// 0.01 and the last critic layer with gain 1, hidden layers with √2, biases 0 (cleanrl).
#[derive(Debug)]
pub struct Policy {
    pub(crate) vs: nn::VarStore,
    actor: Mlp,
    critic: Critic,
    pub(crate) log_std: Tensor,
    pub(crate) obs_rms: RunningMeanStd,
    pub(crate) return_rms: RunningMeanStd,
    config: PpoConfig,
    obs_dim: usize,
    action_dim: usize,
    /// Training progress stored in a trainer's checkpoint ([`crate::Ppo::save`]).
    pub(crate) progress: Option<Progress>,
    /// What the embedding application records beside the weights ([`Policy::set_metadata`]).
    pub(crate) metadata: Option<serde_json::Value>,
}

/// How far a training run had got when its checkpoint was written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct Progress {
    /// Env steps collected, summed over envs.
    pub global_step: u64,
    /// Updates done.
    pub iteration: u64,
}

impl Policy {
    /// A freshly initialised policy; weights are drawn from a generator seeded with `seed`.
    pub fn new(config: &PpoConfig, obs_dim: usize, action_dim: usize, seed: u64) -> Self {
        let vs = nn::VarStore::new(Device::Cpu);
        let root = vs.root();
        let mut rng = <Pcg64Mcg as rand::SeedableRng>::seed_from_u64(seed);
        let h = &config.hidden_sizes;
        let actor = Mlp::new(
            &(&root / "actor"),
            obs_dim,
            h,
            action_dim,
            0.01,
            config.activation,
            &mut rng,
        );
        let critic = Mlp::new(
            &(&root / "critic"),
            obs_dim,
            h,
            1,
            1.0,
            config.activation,
            &mut rng,
        );
        let log_std = root.var(
            "actor_log_std",
            &[action_dim as i64],
            Init::Const(config.init_log_std),
        );
        Self {
            vs,
            actor,
            critic: Critic(critic),
            log_std,
            obs_rms: RunningMeanStd::new(obs_dim),
            return_rms: RunningMeanStd::new(1),
            config: config.clone(),
            obs_dim,
            action_dim,
            progress: None,
            metadata: None,
        }
    }

    /// Observation length.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Action length.
    pub fn action_dim(&self) -> usize {
        self.action_dim
    }

    /// The config the policy was trained with.
    pub fn config(&self) -> &PpoConfig {
        &self.config
    }

    /// The running observation statistics.
    pub fn obs_rms(&self) -> &RunningMeanStd {
        &self.obs_rms
    }

    /// Number of trainable scalars.
    pub fn num_parameters(&self) -> usize {
        self.vs
            .trainable_variables()
            .iter()
            .map(Tensor::numel)
            .sum()
    }

    /// Actor means for normalised observations `[batch, obs_dim]`.
    pub(crate) fn actor_mean(&self, obs: &Tensor) -> Tensor {
        self.actor.forward(obs)
    }

    /// The critic.
    pub(crate) fn critic(&self) -> &Critic {
        &self.critic
    }

    /// The critic as new handles to its tensors, for another thread ([`Critic`]).
    pub(crate) fn critic_handle(&self) -> Critic {
        Critic(self.critic.0.shallow_clone())
    }

    /// Critic values `[batch]` for normalised observations `[batch, obs_dim]`.
    pub(crate) fn value(&self, obs: &Tensor) -> Tensor {
        self.critic.value(obs)
    }

    /// Normalises raw observations with the frozen statistics (identity clip when
    /// normalisation is off); non-finite inputs become 0.
    pub(crate) fn normalize_obs(&self, raw: &[f32], out: &mut [f32]) {
        if self.config.normalize_obs {
            self.obs_rms.normalize(raw, self.config.clip_obs, out);
        } else {
            out.copy_from_slice(raw);
        }
        for v in out.iter_mut() {
            if !v.is_finite() {
                *v = 0.0;
            }
        }
    }

    /// The mean action for each row of `obs` (raw observations, `rows x obs_dim`), clipped to
    /// `[-1, 1]` when `clip_actions` is on: the deterministic policy used for evaluation.
    /// The observation statistics are not updated. Non-finite observation entries count as 0.
    pub fn act_deterministic(&self, obs: &[f32]) -> Result<Vec<f32>, PpoError> {
        if !obs.len().is_multiple_of(self.obs_dim.max(1)) || obs.is_empty() {
            return Err(PpoError::Shape {
                what: "act_deterministic observations (a multiple of obs_dim)",
                expected: self.obs_dim,
                found: obs.len(),
            });
        }
        let rows = obs.len() / self.obs_dim;
        let mut norm = vec![0.0f32; obs.len()];
        self.normalize_obs(obs, &mut norm);
        let mean = tch::no_grad(|| {
            self.actor_mean(&Tensor::from_slice(&norm).view([rows as i64, self.obs_dim as i64]))
        });
        let mut out = vec![0.0f32; rows * self.action_dim];
        mean.contiguous()
            .copy_data(&mut out, rows * self.action_dim);
        if self.config.clip_actions {
            out.iter_mut().for_each(|a| *a = a.clamp(-1.0, 1.0));
        }
        Ok(out)
    }

    /// Writes the checkpoint to `path` atomically: into a temporary file in the same folder,
    /// flushed to disk, then renamed over `path`, so an interrupted write leaves the previous
    /// file intact.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), PpoError> {
        self.save_with(path.as_ref(), &self.return_rms, None)
    }

    /// What the application stored in the file with [`Policy::set_metadata`]: for vgrasp, the
    /// digest of the reference motion and the environment settings the policy was trained in.
    pub fn metadata(&self) -> Option<&serde_json::Value> {
        self.metadata.as_ref()
    }

    /// Stores `metadata` in every file this policy (or its trainer) writes from now on, under
    /// the checkpoint's `metadata` key; `None` writes none (the file is then as before).
    pub fn set_metadata(&mut self, metadata: Option<serde_json::Value>) {
        self.metadata = metadata;
    }

    pub(crate) fn set_config(&mut self, config: PpoConfig) {
        self.config = config;
    }

    /// The training progress recorded in the file this policy was loaded from, if a trainer
    /// wrote it ([`crate::Ppo::save`]).
    pub fn progress(&self) -> Option<Progress> {
        self.progress
    }

    /// [`Policy::save`] with the trainer's live return statistics.
    pub(crate) fn save_with(
        &self,
        path: &Path,
        return_rms: &RunningMeanStd,
        progress: Option<Progress>,
    ) -> Result<(), PpoError> {
        let mut tensors: Vec<NamedTensor> = self
            .vs
            .variables()
            .into_iter()
            .map(|(name, t)| {
                let t = t.detach().to_kind(Kind::Float).contiguous();
                let mut data = vec![0.0f32; t.numel()];
                t.copy_data(&mut data, t.numel());
                NamedTensor {
                    name,
                    shape: t.size(),
                    data,
                }
            })
            .collect();
        tensors.sort_by(|a, b| a.name.cmp(&b.name));
        let ckpt = Checkpoint {
            format: FORMAT.to_owned(),
            version: VERSION,
            obs_dim: self.obs_dim,
            action_dim: self.action_dim,
            config: self.config.clone(),
            obs_rms: self.obs_rms.clone(),
            return_rms: return_rms.clone(),
            progress,
            metadata: self.metadata.clone(),
            tensors,
        };
        write_atomic(path, |w| {
            serde_json::to_writer(&mut *w, &ckpt).map_err(std::io::Error::other)
        })
    }

    /// Reads a checkpoint written by [`Policy::save`].
    pub fn load(path: impl AsRef<Path>) -> Result<Self, PpoError> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|e| PpoError::Io {
            path: path.to_owned(),
            source: e,
        })?;
        Self::from_json_bytes(&bytes, path)
    }

    /// Reads a checkpoint from its bytes, as [`Policy::save`] writes them (`path` names it in
    /// errors): a policy compiled into a program, or read from elsewhere than a file.
    pub fn from_json_bytes(bytes: &[u8], path: &Path) -> Result<Self, PpoError> {
        let ckpt: Checkpoint = serde_json::from_slice(bytes).map_err(|e| PpoError::Parse {
            path: path.to_owned(),
            source: e,
        })?;
        let corrupt = |reason: String| PpoError::Corrupt {
            path: path.to_owned(),
            reason,
        };
        if ckpt.format != FORMAT || ckpt.version != VERSION {
            return Err(corrupt(format!(
                "format {:?} version {}, expected {FORMAT:?} version {VERSION}",
                ckpt.format, ckpt.version
            )));
        }
        ckpt.config
            .derive(1)
            .map_err(|e| corrupt(format!("config: {e}")))?;
        if ckpt.obs_rms.dim() != ckpt.obs_dim
            || ckpt.obs_rms.var.len() != ckpt.obs_dim
            || !ckpt.obs_rms.is_valid()
            || ckpt.return_rms.dim() != 1
            || ckpt.return_rms.var.len() != 1
            || !ckpt.return_rms.is_valid()
        {
            return Err(corrupt(
                "observation or return statistics are inconsistent".into(),
            ));
        }
        let mut policy = Policy::new(&ckpt.config, ckpt.obs_dim, ckpt.action_dim, 0);
        let mut vars = policy.vs.variables();
        if vars.len() != ckpt.tensors.len() {
            return Err(corrupt(format!(
                "{} tensors, the network has {}",
                ckpt.tensors.len(),
                vars.len()
            )));
        }
        for nt in &ckpt.tensors {
            let Some(var) = vars.remove(&nt.name) else {
                return Err(corrupt(format!("unexpected tensor {:?}", nt.name)));
            };
            if var.size() != nt.shape || nt.data.len() != var.numel() {
                return Err(corrupt(format!(
                    "tensor {:?} has shape {:?} and {} values, the network needs {:?}",
                    nt.name,
                    nt.shape,
                    nt.data.len(),
                    var.size()
                )));
            }
            if nt.data.iter().any(|v| !v.is_finite()) {
                return Err(corrupt(format!(
                    "tensor {:?} has non-finite values",
                    nt.name
                )));
            }
            let src = Tensor::from_slice(&nt.data).view(nt.shape.as_slice());
            tch::no_grad(|| {
                var.shallow_clone().copy_(&src);
            });
        }
        policy.obs_rms = ckpt.obs_rms;
        policy.return_rms = ckpt.return_rms;
        policy.progress = ckpt.progress;
        policy.metadata = ckpt.metadata;
        Ok(policy)
    }

    /// Reads a checkpoint and checks it was trained for `obs_dim` and `action_dim`
    /// ([`PpoError::DimMismatch`] otherwise).
    pub fn load_for(
        path: impl AsRef<Path>,
        obs_dim: usize,
        action_dim: usize,
    ) -> Result<Self, PpoError> {
        let path = path.as_ref();
        let p = Self::load(path)?;
        let mismatch = |what, expected, found| PpoError::DimMismatch {
            path: path.to_owned(),
            what,
            expected,
            found,
        };
        if p.obs_dim != obs_dim {
            return Err(mismatch("obs_dim", obs_dim, p.obs_dim));
        }
        if p.action_dim != action_dim {
            return Err(mismatch("action_dim", action_dim, p.action_dim));
        }
        Ok(p)
    }
}

const FORMAT: &str = "vg-ppo-checkpoint";
const VERSION: u32 = 1;

#[derive(Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
struct Checkpoint {
    format: String,
    version: u32,
    obs_dim: usize,
    action_dim: usize,
    config: PpoConfig,
    obs_rms: RunningMeanStd,
    return_rms: RunningMeanStd,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    progress: Option<Progress>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    metadata: Option<serde_json::Value>,
    tensors: Vec<NamedTensor>,
}

#[derive(Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
struct NamedTensor {
    name: String,
    shape: Vec<i64>,
    data: Vec<f32>,
}

/// Streams `write` into a temporary sibling of `path`, syncs it, and renames it over `path`.
fn write_atomic(
    path: &Path,
    write: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<()>,
) -> Result<(), PpoError> {
    let io = |p: &Path| {
        let p: PathBuf = p.to_owned();
        move |e| PpoError::Io { path: p, source: e }
    };
    let name = path.file_name().ok_or_else(|| PpoError::Io {
        path: path.to_owned(),
        source: std::io::Error::new(std::io::ErrorKind::InvalidInput, "no file name"),
    })?;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_owned(),
        _ => PathBuf::from("."),
    };
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(name);
    tmp_name.push(format!(".tmp-{}", std::process::id()));
    let tmp = dir.join(tmp_name);
    let result = (|| {
        let f = std::fs::File::create(&tmp).map_err(io(&tmp))?;
        let mut w = std::io::BufWriter::with_capacity(1 << 16, f);
        write(&mut w).map_err(io(&tmp))?;
        let f = w.into_inner().map_err(|e| io(&tmp)(e.into_error()))?;
        f.sync_all().map_err(io(&tmp))?;
        drop(f);
        std::fs::rename(&tmp, path).map_err(io(path))?;
        // Make the rename itself durable; not every platform can open a folder, so best effort.
        if let Ok(d) = std::fs::File::open(&dir) {
            let _ = d.sync_all();
        }
        Ok(())
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orthogonal_is_orthogonal() {
        let mut rng = <Pcg64Mcg as rand::SeedableRng>::seed_from_u64(3);
        for (r, c) in [(5, 3), (3, 5), (4, 4)] {
            let q = orthogonal(r, c, 2.0, &mut rng).to_kind(Kind::Double);
            let g = if r >= c {
                q.tr().matmul(&q)
            } else {
                q.matmul(&q.tr())
            };
            let k = r.min(c) as i64;
            let err = (g - Tensor::eye(k, (Kind::Double, Device::Cpu)) * 4.0)
                .abs()
                .max()
                .double_value(&[]);
            assert!(err < 1e-5, "{r}x{c}: {err}");
        }
    }
}
