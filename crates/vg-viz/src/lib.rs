//! Viewing grasp episodes from [`vg_env::SceneState`] snapshots (what
//! `vg_train::run_episode` records at every control step).
//!
//! - [`render`] (feature `render`): an offscreen wgpu renderer, one frame as an
//!   [`render::Image`] (RGBA) or PNG, a whole episode as a GIF.
//! - [`mcap`] (feature `mcap`): episodes as an MCAP file for Foxglove's 3D view.
//! - [`gltf`] (feature `gltf`): an episode or a reference motion as binary glTF 2.0, and the
//!   BVH skeleton of a hand.
//! - [`plot`] (feature `plots`): charts with plotters, PNG or SVG (joint angles per stage, training
//!   curves, sweeps), with a bundled font.
//!
//! All four are on by default; an app that wants only the MCAP recording builds with
//! `default-features = false, features = ["mcap"]` and compiles no wgpu.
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

#[cfg(feature = "gltf")]
pub mod gltf;
#[cfg(feature = "mcap")]
pub mod mcap;
#[cfg(feature = "plots")]
pub mod plot;
#[cfg(feature = "render")]
pub mod render;
