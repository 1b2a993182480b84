//! Viewing grasp episodes from [`vg_env::SceneState`] snapshots (what
//! `vg_train::run_episode` records at every control step).
//!
//! - [`render`] (feature `render`, on by default): an offscreen wgpu renderer, one frame as an
//!   [`render::Image`] (RGBA) or PNG, a whole episode as a GIF.
//!
//! ```no_run
//! use vg_viz::render::{RenderOptions, Renderer, frame_camera};
//! # fn scene() -> vg_env::SceneState { unimplemented!() }
//! let scene = scene();
//! let opts = RenderOptions::default();
//! let mut renderer = Renderer::new()?; // a GPU when there is one, else llvmpipe on the CPU
//! let camera = frame_camera(std::slice::from_ref(&scene), &opts);
//! let image = renderer.render(&scene, &camera, &opts)?;
//! std::fs::write("grasp.png", image.to_png()?)?;
//! # Ok::<(), anyhow::Error>(())
//! ```

#[cfg(feature = "render")]
pub mod render;
