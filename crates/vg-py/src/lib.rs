//! `vgrasp._vgrasp`: the Rust half of the `vgrasp` Python package.
//!
//! Two classes over vg-env, wrapped by the Gymnasium classes of `python/vgrasp/env.py`:
//! * `Env`: one [`GraspEnv`] (`vgrasp.GraspEnv`);
//! * `VectorEnv`: an [`EnvPool`] stepped on its rayon threads with the GIL released
//!   (`vgrasp.GraspVectorEnv`);
//!
//! `evaluate`, vg-train's evaluation with a Python callable as the controller
//! (`vgrasp.evaluate`), and `reconstruct`, vg-recon's reconstruction with every stage as numpy
//! arrays (`vgrasp.reconstruct`).
//!
//! Actions come in `[-1, 1]` and are scaled by [`EnvConfig::scale_actions`], as `vgrasp train`
//! scales a policy's outputs. Settings come from a run-config TOML (`vgrasp train --config`'s
//! format; only its `hand` and `[env]` are read), by default the bundled
//! `assets/config/default.toml`, compiled in. Bad arguments raise `ValueError` or `TypeError`
//! naming the argument; nothing panics across the boundary.

use std::path::Path;

use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use vg_env::{ACT_DIM, EnvConfig, EnvError, EnvPool, GraspEnv, ObjectKind, StepInfo};
use vg_filter::Motion;
use vg_filter::reference::ReferenceFile;
use vg_hand::HandSpec;

fn value_error(what: &str, e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(format!("{what}: {e}"))
}

fn env_error(e: EnvError) -> PyErr {
    match e {
        EnvError::NeedsReset => PyRuntimeError::new_err(e.to_string()),
        other => PyValueError::new_err(other.to_string()),
    }
}

/// What both classes are built from.
struct Settings {
    cfg: EnvConfig,
    hand: String,
    spec: HandSpec,
    reference: Motion,
    /// The reference's size variants (none in most files).
    sizes: Vec<vg_env::SizeVariant>,
}

/// The `hand` and `[env]` of a run-config TOML; other sections are `vgrasp train`'s.
#[derive(serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
struct RunSettings {
    #[serde(default)]
    hand: Option<String>,
    #[serde(default)]
    env: EnvConfig,
}

fn hand_spec(name: &str) -> PyResult<HandSpec> {
    vg_train::hand_spec(name).map_err(|e| value_error("hand", format!("{e:#}")))
}

fn settings(
    reference: Option<&str>,
    object: Vec<String>,
    lambda_range: (f64, f64),
    hand: Option<&str>,
    config: Option<&str>,
) -> PyResult<Settings> {
    let (text, cfg_name) = match config {
        Some(p) => (
            std::fs::read_to_string(p).map_err(|e| value_error(&format!("config {p}"), e))?,
            p.to_string(),
        ),
        None => (
            vg_train::bundled::CONFIG_TOML.to_string(),
            "the bundled settings".to_string(),
        ),
    };
    // a key the file leaves out keeps the bundled settings' value, as in `vgrasp train`
    let defaults: toml::Table = toml::from_str(vg_train::bundled::CONFIG_TOML)
        .map_err(|e| value_error("the bundled settings", e))?;
    let run: RunSettings = vg_train::util::parse_over(&text, Path::new(&cfg_name), defaults)
        .map_err(|e| value_error("config", format!("{e:#}")))?;
    let mut cfg = run.env;
    if object.is_empty() {
        return Err(PyValueError::new_err(
            "object: at least one object is needed",
        ));
    }
    match object.as_slice() {
        // a mesh file: [env.object.mesh] of the config sets its other options
        [one] if vg_env::ObjectConfig::is_mesh_path(one) => {
            cfg.object.use_mesh(Path::new(one));
            let m = cfg.object.mesh.as_ref().expect("just set");
            vg_mesh::ObjectMesh::load(m).map_err(|e| value_error("object", e))?;
        }
        _ => {
            cfg.object.kinds = object
                .iter()
                .map(|o| {
                    o.parse::<ObjectKind>()
                        .map_err(|e| value_error("object", e))
                })
                .collect::<PyResult<_>>()?;
        }
    }
    cfg.object.lambda_range = [lambda_range.0, lambda_range.1];
    cfg.validate().map_err(|e| value_error("settings", e))?;
    let hand_name = hand
        .map(str::to_string)
        .or(run.hand)
        .unwrap_or_else(|| "normal".into());
    let spec = hand_spec(&hand_name)?;
    // the reference file as a run reads it (vg_train::Reference): its motion and size variants
    let r = match reference {
        Some(p) => vg_train::Reference::read(Path::new(p)),
        None => vg_train::Reference::bundled(),
    }
    .map_err(|e| value_error("reference", format!("{e:#}")))?;
    let (reference, sizes) = (r.motion, r.sizes);
    Ok(Settings {
        cfg,
        hand: hand_name,
        spec,
        reference,
        sizes,
    })
}

/// A JSON value as Python objects (dicts, lists, floats, ints, bools, None).
fn to_py<'py>(py: Python<'py>, v: &serde_json::Value) -> PyResult<Bound<'py, PyAny>> {
    use serde_json::Value;
    Ok(match v {
        Value::Null => py.None().into_bound(py),
        Value::Bool(b) => b.into_pyobject(py)?.to_owned().into_any(),
        Value::Number(n) => match n.as_i64() {
            Some(i) => i.into_pyobject(py)?.into_any(),
            None => n.as_f64().unwrap_or(f64::NAN).into_pyobject(py)?.into_any(),
        },
        Value::String(s) => s.into_pyobject(py)?.into_any(),
        Value::Array(a) => {
            let items = a
                .iter()
                .map(|x| to_py(py, x))
                .collect::<PyResult<Vec<_>>>()?;
            PyList::new(py, items)?.into_any()
        }
        Value::Object(m) => {
            let d = PyDict::new(py);
            for (k, x) in m {
                d.set_item(k, to_py(py, x)?)?;
            }
            d.into_any()
        }
    })
}

/// A step's details as a dict: every reward term (`reward_terms`), the tips' physical contact
/// (`tip_contact`) and proximity (`tip_near`), the deepest penetration (`penetration`, m) and,
/// only on the step that ends an episode, its summary (`episode`: Sim, `eta` and `eta_step`,
/// ...).
///
/// A value that does not exist (η of an episode whose five tips never all touched, the summary
/// before the last step) is left out rather than given as `None`: Gymnasium's vector envs merge
/// the infos of their environments key by key into typed arrays with `_key` masks, and fail on
/// a key that is `None` in one environment and a number or a dict in another.
fn info_dict<'py>(py: Python<'py>, info: &StepInfo) -> PyResult<Bound<'py, PyDict>> {
    let d = serialized(py, info)?.cast_into::<PyDict>()?;
    if let Some(r) = d.get_item("reward")? {
        d.set_item("reward_terms", r)?;
        d.del_item("reward")?;
    }
    match &info.episode {
        Some(ep) => d.set_item("episode", episode_dict(py, ep)?)?,
        None => d.del_item("episode")?,
    }
    drop_none(&d)?;
    Ok(d)
}

/// An episode's summary as a dict, η flattened to `eta` and `eta_step` (both left out when the
/// five tips never all touched), keys without a value left out.
fn episode_dict<'py>(py: Python<'py>, ep: &vg_env::EpisodeInfo) -> PyResult<Bound<'py, PyDict>> {
    let d = serialized(py, ep)?.cast_into::<PyDict>()?;
    d.set_item("eta", ep.eta.map(|e| e.value))?;
    d.set_item("eta_step", ep.eta.map(|e| e.step))?;
    drop_none(&d)?;
    Ok(d)
}

/// Removes the `None` values of `d` and of the dicts inside it.
fn drop_none(d: &Bound<'_, PyDict>) -> PyResult<()> {
    let keys: Vec<Bound<'_, PyAny>> = d.keys().iter().collect();
    for k in keys {
        let v = d.get_item(&k)?.expect("a key just listed");
        if v.is_none() {
            d.del_item(&k)?;
        } else if let Ok(inner) = v.cast::<PyDict>() {
            drop_none(inner)?;
        }
    }
    Ok(())
}

/// A serializable value (a step's details, an episode's summary, a hold result) as Python
/// objects.
fn serialized<'py>(py: Python<'py>, v: &impl serde::Serialize) -> PyResult<Bound<'py, PyAny>> {
    let v = serde_json::to_value(v).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    to_py(py, &v)
}

/// `values` as a 2-D array of `cols` columns (row-major, no further copy).
fn rows<T: numpy::Element>(py: Python<'_>, values: Vec<T>, cols: usize) -> Bound<'_, PyArray2<T>> {
    let n = values.len() / cols;
    PyArray1::from_vec(py, values)
        .reshape([n, cols])
        .expect("a whole number of rows")
}

/// The action's values, `n` of them (a NaN among them is the environment's error to raise,
/// naming the action).
fn unit_action<'a>(action: &'a PyReadonlyArray1<'_, f32>, n: usize) -> PyResult<&'a [f32]> {
    let a = action.as_slice().map_err(|e| value_error("action", e))?;
    if a.len() != n {
        return Err(PyValueError::new_err(format!(
            "action: expected {n} values, got {}",
            a.len()
        )));
    }
    Ok(a)
}

/// A float32 array and a float64 array, for Python.
type F32<'py> = Bound<'py, PyArray1<f32>>;
type F64<'py> = Bound<'py, PyArray1<f64>>;

/// One grasp environment (`vgrasp.GraspEnv` wraps it).
#[pyclass(module = "vgrasp._vgrasp")]
struct Env {
    env: GraspEnv,
    action: Vec<f64>,
    /// Made at the first `render` (a GPU when there is one, else llvmpipe).
    renderer: Option<vg_viz::render::Renderer>,
    /// The episode's camera, framed on the first frame rendered after a reset, with the
    /// options it was framed for.
    camera: Option<(vg_viz::render::RenderOptions, vg_viz::render::Camera)>,
}

#[pymethods]
impl Env {
    #[new]
    #[pyo3(signature = (reference=None, object=vec!["sphere".to_string()], lambda_range=(0.5, 1.0), hand=None, config=None))]
    fn new(
        reference: Option<&str>,
        object: Vec<String>,
        lambda_range: (f64, f64),
        hand: Option<&str>,
        config: Option<&str>,
    ) -> PyResult<Self> {
        let s = settings(reference, object, lambda_range, hand, config)?;
        let n = s.cfg.act_dim();
        let env = GraspEnv::with_size_variants(s.cfg, s.spec, &s.reference, &s.sizes)
            .map_err(env_error)?;
        Ok(Env {
            env,
            action: vec![0.0; n],
            renderer: None,
            camera: None,
        })
    }

    /// Values per observation.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.env.obs_dim()
    }

    /// Values per action (20 joints, 3 more with a learned wrist).
    #[getter]
    fn act_dim(&self) -> usize {
        self.env.act_dim()
    }

    /// Control steps per episode.
    #[getter]
    fn episode_steps(&self) -> usize {
        self.env.episode_steps()
    }

    /// Control rate, Hz.
    #[getter]
    fn control_hz(&self) -> f64 {
        self.env.config().control_hz
    }

    /// The environment settings, as the `[env]` TOML section.
    fn config_toml(&self) -> PyResult<String> {
        toml::to_string(self.env.config()).map_err(|e| PyRuntimeError::new_err(e.to_string()))
    }

    /// Starts an episode: `seed` re-seeds the environment, `None` goes on with its generator.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> Bound<'py, PyArray1<f32>> {
        self.camera = None;
        PyArray1::from_slice(py, self.env.reset(seed))
    }

    /// The scene now as an RGB image, `uint8 [height, width, 3]`, from the project's renderer
    /// (`vgrasp render`'s): the simulated hand, the reference hand as a red ghost
    /// (`reference_overlay`), the object, the fingertip centroid and the object's centre. The
    /// camera is framed on the first frame rendered after a reset and kept for the episode.
    #[pyo3(signature = (width=640, height=480, view="three-quarter", reference_overlay=true))]
    fn render<'py>(
        &mut self,
        py: Python<'py>,
        width: u32,
        height: u32,
        view: &str,
        reference_overlay: bool,
    ) -> PyResult<Bound<'py, numpy::PyArray3<u8>>> {
        if !(1..=8192).contains(&width) || !(1..=8192).contains(&height) {
            return Err(PyValueError::new_err(format!(
                "width, height: each 1 to 8192 pixels, got {width}x{height}"
            )));
        }
        let opts = vg_viz::render::RenderOptions {
            width,
            height,
            view: view.parse().map_err(|e| value_error("view", e))?,
            show_hulls: false,
            reference_overlay,
        };
        let scene = self
            .env
            .scene_state()
            .ok_or_else(|| PyRuntimeError::new_err("call reset first"))?;
        if self.camera.as_ref().is_none_or(|(o, _)| *o != opts) {
            let camera = vg_viz::render::frame_camera(std::slice::from_ref(&scene), &opts);
            self.camera = Some((opts.clone(), camera));
        }
        if self.renderer.is_none() {
            let r = py
                .detach(vg_viz::render::Renderer::new)
                .map_err(|e| PyRuntimeError::new_err(format!("no renderer: {e:#}")))?;
            self.renderer = Some(r);
        }
        let (renderer, (_, camera)) = (
            self.renderer.as_mut().expect("made above"),
            self.camera.as_ref().expect("framed above"),
        );
        let img = py
            .detach(|| renderer.render(&scene, camera, &opts))
            .map_err(|e| PyRuntimeError::new_err(format!("render: {e:#}")))?;
        let rgb: Vec<u8> = img
            .rgba
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect();
        PyArray1::from_vec(py, rgb)
            .reshape([height as usize, width as usize, 3])
            .map_err(|e| PyRuntimeError::new_err(e.to_string()))
    }

    /// One control step with a `[-1, 1]` action: `(obs, reward, terminated, truncated, info)`.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: PyReadonlyArray1<'py, f32>,
    ) -> PyResult<(F32<'py>, f64, bool, bool, Bound<'py, PyDict>)> {
        let unit = unit_action(&action, self.action.len())?;
        self.env.config().scale_action(unit, &mut self.action);
        let s = self.env.step(&self.action).map_err(env_error)?;
        let obs = PyArray1::from_slice(py, s.obs);
        let info = info_dict(py, s.info)?;
        Ok((obs, s.reward, s.terminated, s.truncated, info))
    }

    /// The hold test of a finished episode (`seconds` under gravity, the grip kept): a dict with
    /// `displacement` (m), `speed` (m/s), `success`, `solver` and `seconds`.
    #[pyo3(signature = (seconds=vg_env::HOLD_SECONDS))]
    fn hold_test<'py>(&mut self, py: Python<'py>, seconds: f64) -> PyResult<Bound<'py, PyAny>> {
        if !(seconds.is_finite() && seconds > 0.0) {
            return Err(PyValueError::new_err(format!(
                "seconds: must be > 0, got {seconds}"
            )));
        }
        let h = self.env.hold_test(seconds).map_err(env_error)?;
        serialized(py, &h)
    }

    /// The simulated and the reference joint angles now, radians (two arrays of 20).
    fn joint_angles<'py>(&self, py: Python<'py>) -> PyResult<(F64<'py>, F64<'py>)> {
        let (sim, reference) = self
            .env
            .joint_angles()
            .ok_or_else(|| PyRuntimeError::new_err("call reset first"))?;
        Ok((
            PyArray1::from_slice(py, &sim),
            PyArray1::from_slice(py, &reference),
        ))
    }
}

/// `num_envs` grasp environments stepped in parallel (`vgrasp.GraspVectorEnv` wraps it), with
/// same-step autoreset.
#[pyclass(module = "vgrasp._vgrasp")]
struct VectorEnv {
    pool: EnvPool,
    cfg: EnvConfig,
    scaled: Vec<f32>,
}

#[pymethods]
impl VectorEnv {
    #[new]
    #[pyo3(signature = (num_envs, reference=None, object=vec!["sphere".to_string()], lambda_range=(0.5, 1.0), hand=None, config=None, threads=None))]
    fn new(
        num_envs: usize,
        reference: Option<&str>,
        object: Vec<String>,
        lambda_range: (f64, f64),
        hand: Option<&str>,
        config: Option<&str>,
        threads: Option<usize>,
    ) -> PyResult<Self> {
        if num_envs == 0 {
            return Err(PyValueError::new_err("num_envs: must be at least 1"));
        }
        let s = settings(reference, object, lambda_range, hand, config)?;
        let pool = EnvPool::with_size_variants(
            num_envs,
            threads.unwrap_or(0),
            &s.cfg,
            &s.spec,
            &s.reference,
            &s.sizes,
        )
        .map_err(env_error)?;
        Ok(VectorEnv {
            scaled: vec![0.0; num_envs * s.cfg.act_dim()],
            pool,
            cfg: s.cfg,
        })
    }

    /// Number of environments.
    #[getter]
    fn num_envs(&self) -> usize {
        self.pool.len()
    }

    /// Values per observation.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.pool.obs_dim()
    }

    /// Values per action.
    #[getter]
    fn act_dim(&self) -> usize {
        self.pool.act_dim()
    }

    /// Resets every environment (environment `i` seeded from `(seed, i)`; `None` goes on with
    /// their generators): the observations, `num_envs × obs_dim`.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> Bound<'py, PyArray2<f32>> {
        let od = self.pool.obs_dim();
        rows(py, self.pool.reset(seed).to_vec(), od)
    }

    /// Steps every environment with `[-1, 1]` actions (`num_envs × act_dim`), the GIL released
    /// while the pool steps. Returns `(obs, rewards, terminated, truncated, final_obs, infos)`;
    /// an environment whose episode ended has been reset in the same step, its row of
    /// `final_obs` holding the last observation of the old episode. `infos` holds per-env
    /// arrays: `reward_terms` (`num_envs × 10`, [`vg_env::reward::REWARD_TERM_NAMES`] order),
    /// `tip_contact` and `tip_near` (`num_envs × 5`), `penetration`, and `episodes`, a list of
    /// `(env, summary)` for the episodes that ended.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<(
        Bound<'py, PyArray2<f32>>,
        Bound<'py, PyArray1<f32>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray2<f32>>,
        Bound<'py, PyDict>,
    )> {
        let (n, ad, od) = (self.pool.len(), self.pool.act_dim(), self.pool.obs_dim());
        let shape = actions.shape().to_vec();
        if shape != [n, ad] {
            return Err(PyValueError::new_err(format!(
                "actions: expected shape ({n}, {ad}), got {shape:?}"
            )));
        }
        // a NaN is the pool's error to raise, naming the env and the action
        let unit = actions.as_slice().map_err(|e| value_error("actions", e))?;
        self.cfg.scale_actions(unit, &mut self.scaled);
        let (pool, scaled) = (&mut self.pool, &self.scaled);
        py.detach(|| pool.step(scaled)).map_err(env_error)?;
        let p = &self.pool;
        let obs = rows(py, p.obs.clone(), od);
        let final_obs = rows(py, p.final_obs.clone(), od);
        let rewards = PyArray1::from_slice(py, &p.rewards);
        let terminated = PyArray1::from_slice(py, &p.terminated);
        let truncated = PyArray1::from_slice(py, &p.truncated);
        let terms: Vec<f32> = p
            .infos
            .iter()
            .flat_map(|i| i.reward.values().map(|v| v as f32))
            .collect();
        let tip = |f: fn(&StepInfo) -> [bool; 5]| rows(py, p.infos.iter().flat_map(f).collect(), 5);
        let infos = PyDict::new(py);
        infos.set_item(
            "reward_terms",
            rows(py, terms, vg_env::reward::REWARD_TERM_NAMES.len()),
        )?;
        infos.set_item("tip_contact", tip(|i| i.tip_contact))?;
        infos.set_item("tip_near", tip(|i| i.tip_near))?;
        let pen: Vec<f32> = p.infos.iter().map(|i| i.penetration as f32).collect();
        infos.set_item("penetration", PyArray1::from_vec(py, pen))?;
        let mut episodes = Vec::new();
        for (i, info) in p.infos.iter().enumerate() {
            if let Some(e) = &info.episode {
                episodes.push((i, episode_dict(py, e)?.into_any()));
            }
        }
        infos.set_item("episodes", episodes)?;
        Ok((obs, rewards, terminated, truncated, final_obs, infos))
    }
}

/// Plays one episode in Rust alone from `reset(seed)` with the given `[-1, 1]` actions (one
/// row per step, stopping early if the episode ends) and returns the observations, reset's
/// first: the reference the Python classes are checked against.
#[pyfunction]
#[pyo3(signature = (seed, actions, reference=None, object=vec!["sphere".to_string()], lambda_range=(0.5, 1.0), hand=None, config=None))]
#[allow(clippy::too_many_arguments)]
fn rollout<'py>(
    py: Python<'py>,
    seed: u64,
    actions: PyReadonlyArray2<'py, f32>,
    reference: Option<&str>,
    object: Vec<String>,
    lambda_range: (f64, f64),
    hand: Option<&str>,
    config: Option<&str>,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let s = settings(reference, object, lambda_range, hand, config)?;
    let ad = s.cfg.act_dim();
    let shape = actions.shape().to_vec();
    if shape.len() != 2 || shape[1] != ad {
        return Err(PyValueError::new_err(format!(
            "actions: expected shape (steps, {ad}), got {shape:?}"
        )));
    }
    let unit = actions.as_slice().map_err(|e| value_error("actions", e))?;
    let mut env = GraspEnv::with_size_variants(s.cfg.clone(), s.spec, &s.reference, &s.sizes)
        .map_err(env_error)?;
    let mut out = env.reset(Some(seed)).to_vec();
    let od = env.obs_dim();
    let mut act = vec![0.0f64; ad];
    for row in unit.chunks(ad) {
        s.cfg.scale_action(row, &mut act);
        let step = env.step(&act).map_err(env_error)?;
        out.extend_from_slice(step.obs);
        if step.terminated || step.truncated {
            break;
        }
    }
    Ok(rows(py, out, od))
}

/// Plays `episodes` episodes of one object and size with `policy` (a callable from the
/// observation, a float32 array, to actions in [-1, 1]; `None` plays the no-learning baseline,
/// the reference's feedforward alone) and returns what `vgrasp eval --json` prints: Sim, η over
/// the episodes that grasped (`None` when none did), the grasp rate, the hold test, penetration
/// and every episode, with the baseline on the same episodes beside it under
/// `compare_baseline`.
#[pyfunction]
#[pyo3(signature = (policy=None, *, object="sphere", lambda_=0.75, episodes=10, seed=0, jitter=0.005, reference=None, hand=None, config=None, compare_baseline=false, label=None))]
#[allow(clippy::too_many_arguments)]
fn evaluate<'py>(
    py: Python<'py>,
    policy: Option<Bound<'py, PyAny>>,
    object: &str,
    lambda_: f64,
    episodes: usize,
    seed: u64,
    jitter: f64,
    reference: Option<&str>,
    hand: Option<&str>,
    config: Option<&str>,
    compare_baseline: bool,
    label: Option<String>,
) -> PyResult<Bound<'py, PyAny>> {
    if episodes == 0 {
        return Err(PyValueError::new_err("episodes: must be at least 1"));
    }
    if !(lambda_.is_finite() && lambda_ > 0.0) {
        return Err(value_error(
            "lambda_",
            format!("must be > 0, got {lambda_}"),
        ));
    }
    if !(jitter.is_finite() && jitter >= 0.0) {
        return Err(value_error("jitter", format!("must be >= 0, got {jitter}")));
    }
    let kind = if vg_env::ObjectConfig::is_mesh_path(object) {
        ObjectKind::Mesh
    } else {
        object.parse().map_err(|e| value_error("object", e))?
    };
    let s = settings(
        reference,
        vec![object.to_string()],
        (lambda_, lambda_),
        hand,
        config,
    )?;
    let base_env = vg_train::baseline_env(&s.cfg);
    let case = |env| vg_train::EvalCase {
        env,
        hand: &s.hand,
        reference: &s.reference,
        sizes: &s.sizes,
        kind,
        lambda: lambda_,
        jitter,
        episodes,
        seed,
    };
    // the callable's own exception, raised as it is once the episode stops
    let raised: std::cell::RefCell<Option<PyErr>> = std::cell::RefCell::new(None);
    let fail = |e: anyhow::Error| {
        raised
            .borrow_mut()
            .take()
            .unwrap_or_else(|| PyValueError::new_err(format!("{e:#}")))
    };
    let summary = match &policy {
        Some(f) => {
            let act = |obs: &[f32]| -> anyhow::Result<Vec<f32>> {
                let out = f
                    .call1((PyArray1::from_slice(py, obs),))
                    .and_then(|a| a.extract::<Vec<f32>>());
                out.map_err(|e| {
                    let msg = format!("policy: {e}");
                    *raised.borrow_mut() = Some(e);
                    anyhow::anyhow!(msg)
                })
            };
            let name = match label {
                Some(l) => l,
                None => f
                    .getattr("__qualname__")
                    .and_then(|n| n.extract::<String>())
                    .unwrap_or_else(|_| "python policy".into()),
            };
            let driver = vg_train::Driver::Controller(&act);
            vg_train::evaluate(&case(&s.cfg), &driver, &name, false)
                .map_err(fail)?
                .0
        }
        None => {
            vg_train::evaluate(
                &case(&base_env),
                &vg_train::Driver::Zero,
                vg_train::BASELINE_LABEL,
                false,
            )
            .map_err(fail)?
            .0
        }
    };
    let summary = if compare_baseline && policy.is_some() {
        let (base, _) = vg_train::evaluate(
            &case(&base_env),
            &vg_train::Driver::Zero,
            vg_train::BASELINE_LABEL,
            false,
        )
        .map_err(fail)?;
        summary.with_baseline(base)
    } else {
        summary
    };
    serialized(py, &summary)
}

/// The joint names, then the wrist's axes: what each action value drives.
/// A time option (`start`, `end`): a frame (int) or a string (`"2.5s"` seconds, `"300"` a frame).
fn time_arg(what: &str, v: Option<&Bound<'_, PyAny>>) -> PyResult<Option<String>> {
    let Some(v) = v else { return Ok(None) };
    if v.is_none() {
        return Ok(None);
    }
    if let Ok(s) = v.extract::<String>() {
        return Ok(Some(s));
    }
    if let Ok(i) = v.extract::<u64>() {
        return Ok(Some(i.to_string()));
    }
    Err(PyTypeError::new_err(format!(
        "{what}: expected a frame (int) or a string such as \"2.5s\" (seconds) or \"300\" (a frame), got {}",
        v.get_type().name()?
    )))
}

/// Reconstructs the reference motion from a recording (a keypoints JSON, a BVH or a CSV of the
/// 20 angles) as `vgrasp reconstruct` does, and returns every stage: a dict with `stages`
/// (`{"raw": array [frames, 20], "filtered": ..., "optimized": ..., "final": ...}`, degrees,
/// float64, up to `until`), `fps`, `joint_names`, `report` (each stage's jitter, largest step,
/// E1, E2, limit violations and time, and the CMA-ES windows), `format`, `notes`, `details` and
/// `reference_json` (the reference file's text, which `GraspEnv(reference=...)` reads once
/// written to a file). `smooth` overrides `[final] smooth`, the weight of the second
/// differences in the final stage (0: bound to Table 1 alone, the paper's).
#[pyfunction]
#[pyo3(signature = (path, *, format=None, hand="right", fps=30.0, fps_out=30.0, start=None, end=None, keypoint_units=None, bvh_map=None, object_track=None, grasp=None, until="final", config=None, windows=None, window_frames=None, budget=None, seed=None, smooth=None))]
#[allow(clippy::too_many_arguments)]
fn reconstruct<'py>(
    py: Python<'py>,
    path: std::path::PathBuf,
    format: Option<&str>,
    hand: &str,
    fps: f64,
    fps_out: f64,
    start: Option<Bound<'py, PyAny>>,
    end: Option<Bound<'py, PyAny>>,
    keypoint_units: Option<f64>,
    bvh_map: Option<std::path::PathBuf>,
    object_track: Option<std::path::PathBuf>,
    grasp: Option<&str>,
    until: &str,
    config: Option<std::path::PathBuf>,
    windows: Option<usize>,
    window_frames: Option<usize>,
    budget: Option<u64>,
    seed: Option<u64>,
    smooth: Option<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    use vg_recon::{InputFormat, InputOptions, ReconstructConfig, Stage};
    let format = format
        .map(|f| {
            InputFormat::from_name(f).ok_or_else(|| {
                PyValueError::new_err(format!(
                    "format: {f:?}; expected keypoints, bvh, csv or openpose (a video goes through `vgrasp pose` first)"
                ))
            })
        })
        .transpose()?;
    let hand = match hand {
        "right" => vg_filter::angles::Handedness::Right,
        "left" => vg_filter::angles::Handedness::Left,
        h => {
            return Err(PyValueError::new_err(format!(
                "hand: {h:?}; expected \"right\" or \"left\""
            )));
        }
    };
    let until = Stage::from_name(until).ok_or_else(|| {
        PyValueError::new_err(format!(
            "until: {until:?}; expected raw, filtered, optimized or final"
        ))
    })?;
    let grasp_auto = match grasp {
        None => false,
        Some("auto") => true,
        Some(g) => {
            return Err(PyValueError::new_err(format!(
                "grasp: {g:?}; expected \"auto\" or None"
            )));
        }
    };
    if windows.is_some() && window_frames.is_some() {
        return Err(PyValueError::new_err(
            "windows and window_frames: give one, not both",
        ));
    }
    if grasp_auto && (start.is_some() || end.is_some()) {
        return Err(PyValueError::new_err(
            "grasp=\"auto\" chooses the window: leave start and end out",
        ));
    }
    if let Some(u) = keypoint_units
        && !(u.is_finite() && u > 0.0)
    {
        return Err(PyValueError::new_err(format!(
            "keypoint_units: {u}; expected a positive number of metres per unit"
        )));
    }
    let opts = InputOptions {
        format,
        hand,
        fps,
        keypoint_units,
        bvh_map,
        object_track,
        grasp_auto,
        start: time_arg("start", start.as_ref())?,
        end: time_arg("end", end.as_ref())?,
        fps_out,
    };
    let mut cfg = match &config {
        Some(p) => {
            ReconstructConfig::read(p).map_err(|e| value_error("config", format!("{e:#}")))?
        }
        None => ReconstructConfig::default(),
    }
    .with_cmaes_overrides(windows, window_frames, budget, seed);
    if let Some(w) = smooth {
        cfg.final_stage.smooth = w;
        cfg.final_stage
            .validate()
            .map_err(|e| value_error("smooth", format!("{e:#}")))?;
    }
    let input =
        vg_recon::read_input(&path, &opts).map_err(|e| value_error("path", format!("{e:#}")))?;
    let raw = input
        .selected(&opts)
        .map_err(|e| value_error("start/end", format!("{e:#}")))?;
    let rec = py
        .detach(|| vg_recon::reconstruct(raw, &cfg, until, |_, _| {}))
        .map_err(|e| value_error("settings", format!("{e:#}")))?;
    let (last, result) = rec.result();
    let mut provenance = vg_recon::provenance(&input, &opts, last, &cfg);
    provenance["made-by"] = "vgrasp.reconstruct (Python)".into();
    let out = PyDict::new(py);
    let stages = PyDict::new(py);
    for (s, m) in &rec.stages {
        let flat: Vec<f64> = m.frames.iter().flatten().copied().collect();
        stages.set_item(s.name(), rows(py, flat, vg_filter::NUM_JOINTS))?;
    }
    out.set_item("stages", stages)?;
    out.set_item("fps", result.fps)?;
    out.set_item("joint_names", vg_filter::JOINT_NAMES.to_vec())?;
    out.set_item(
        "report",
        serialized(
            py,
            &serde_json::json!({"stages": rec.reports, "windows": rec.windows}),
        )?,
    )?;
    out.set_item("format", serialized(py, &input.format)?)?;
    out.set_item("notes", input.notes.clone())?;
    out.set_item("details", serialized(py, &input.details)?)?;
    out.set_item(
        "reference_json",
        ReferenceFile::new(result, last.name(), provenance).to_json(),
    )?;
    Ok(out)
}

#[pyfunction]
fn action_names(act_dim: usize) -> Vec<String> {
    (0..act_dim).map(vg_env::env::action_name).collect()
}

/// The reward terms in the order of `infos["reward_terms"]`'s columns.
#[pyfunction]
fn reward_term_names() -> Vec<&'static str> {
    vg_env::reward::REWARD_TERM_NAMES.to_vec()
}

#[pymodule]
fn _vgrasp(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Env>()?;
    m.add_class::<VectorEnv>()?;
    m.add_function(wrap_pyfunction!(rollout, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(reconstruct, m)?)?;
    m.add_function(wrap_pyfunction!(action_names, m)?)?;
    m.add_function(wrap_pyfunction!(reward_term_names, m)?)?;
    m.add("JOINT_ACTIONS", ACT_DIM)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
