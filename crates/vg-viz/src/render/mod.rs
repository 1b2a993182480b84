//! An offscreen wgpu renderer for episodes: images of [`SceneState`]s, PNG and GIF encoding.
//!
//! The simulated hand is drawn light grey (palm box, phalanx capsules, fingertip balls), the
//! reference hand as a slimmer translucent red ghost (fainter where the hand or the object hides
//! it), the object light blue, and two markers over everything: the fingertip centroid (blue)
//! and the object's centre of mass (red), with dark rims. A ground with a 1 cm grid and the
//! hand's and object's shadows on it gives depth. The camera frames the scene by itself (one
//! framing for a whole GIF).
//!
//! [`Renderer`] holds one device (a GPU when there is one, else llvmpipe on the CPU) and is
//! reused across frames; [`Renderer::render`] gives an [`Image`], [`write_gif`] encodes a whole
//! episode.

mod anim;
mod draw;
mod gpu;
mod mesh;

use std::fmt;
use std::io::Write;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use vg_env::SceneState;

pub use draw::Camera;
pub use gpu::Renderer;

/// Camera presets, in the hand's directions: the palm is fixed facing down (world `-Z`) with
/// the object under it; each view looks at the middle of the scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum View {
    /// From beyond the fingertips, 40° round toward the thumb, 20° above (the default).
    ThreeQuarter,
    /// From beyond the fingertips back toward the wrist, 8° above.
    Front,
    /// From the thumb side, 8° above.
    Side,
    /// From straight above (the back of the hand), fingers pointing up the image.
    Top,
}

impl std::str::FromStr for View {
    type Err = anyhow::Error;
    fn from_str(s: &str) -> Result<View> {
        Ok(match s {
            "three-quarter" => View::ThreeQuarter,
            "front" => View::Front,
            "side" => View::Side,
            "top" => View::Top,
            other => bail!("view {other:?}: expected three-quarter, front, side or top"),
        })
    }
}

impl fmt::Display for View {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            View::ThreeQuarter => "three-quarter",
            View::Front => "front",
            View::Side => "side",
            View::Top => "top",
        })
    }
}

/// How to render.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderOptions {
    /// Image width, pixels. Default 640.
    pub width: u32,
    /// Image height, pixels. Default 480.
    pub height: u32,
    /// Camera preset. Default [`View::ThreeQuarter`].
    pub view: View,
    /// Draw the reference hand as a red ghost. Default true.
    pub reference_overlay: bool,
    /// Draw a mesh object's collision hulls instead of its surface. Default false.
    pub show_hulls: bool,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            width: 640,
            height: 480,
            view: View::ThreeQuarter,
            reference_overlay: true,
            show_hulls: false,
        }
    }
}

/// A rendered image: rows top to bottom, RGBA, 8 bits sRGB.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// `width * height * 4` bytes.
    pub rgba: Vec<u8>,
}

impl Image {
    /// The image as a PNG file's bytes.
    pub fn to_png(&self) -> Result<Vec<u8>> {
        let mut out = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut out, self.width, self.height);
            enc.set_color(png::ColorType::Rgba);
            enc.set_depth(png::BitDepth::Eight);
            enc.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
            let mut w = enc.write_header().context("PNG encoder")?;
            w.write_image_data(&self.rgba).context("PNG encoder")?;
        }
        Ok(out)
    }
}

impl Renderer {
    /// Renders `scene` from `camera` at `opts`' size, with the reference ghost if asked.
    pub fn render(
        &mut self,
        scene: &SceneState,
        camera: &Camera,
        opts: &RenderOptions,
    ) -> Result<Image> {
        let mut list = draw::DrawList::of(scene, camera, opts.reference_overlay);
        list.show_hulls = opts.show_hulls;
        self.draw(&list, camera, opts.width, opts.height)
    }
}

/// What a render took.
#[derive(Debug, Clone)]
pub struct RenderStats {
    /// Frames rendered.
    pub frames: usize,
    /// Seconds spent rendering (draw and read-back), all frames.
    pub render_seconds: f64,
    /// Seconds spent encoding and writing.
    pub encode_seconds: f64,
}

impl RenderStats {
    /// Mean render time of one frame, s.
    pub fn seconds_per_frame(&self) -> f64 {
        self.render_seconds / self.frames.max(1) as f64
    }
}

/// The camera preset `opts.view` framed on `frames` (one framing for them all).
pub fn frame_camera(frames: &[SceneState], opts: &RenderOptions) -> Camera {
    Camera::frame(
        opts.view,
        frames,
        opts.width,
        opts.height,
        opts.reference_overlay,
    )
}

/// Renders every `every`-th frame of `frames` (the last one always included) with one camera
/// framing them all, and encodes them to `out` as a looping GIF played at the episode's own
/// pace.
pub fn write_gif<W: Write>(
    renderer: &mut Renderer,
    frames: &[SceneState],
    every: usize,
    opts: &RenderOptions,
    out: W,
) -> Result<(W, RenderStats)> {
    if frames.is_empty() {
        bail!("no frames to render");
    }
    if every == 0 {
        bail!("--every must be at least 1");
    }
    let (w, h) = (opts.width, opts.height);
    if w > u32::from(u16::MAX) || h > u32::from(u16::MAX) {
        bail!("image size {w}x{h}: a GIF's sides are at most 65535 pixels");
    }
    let mut picks: Vec<usize> = (0..frames.len()).step_by(every).collect();
    if picks.last() != Some(&(frames.len() - 1)) {
        picks.push(frames.len() - 1);
    }
    // the episode's control step, s (30 Hz by default), times `every`, in hundredths
    let dt = match frames {
        [a, b, ..] if b.time > a.time => b.time - a.time,
        _ => 1.0 / 30.0,
    };
    let delay = ((100.0 * dt * every as f64).round() as u16).max(2);
    let camera = frame_camera(frames, opts);
    // the first and last frames (the open hand and the grasp) give the palette
    let mut render_seconds = 0.0;
    let mut render = |i: usize, renderer: &mut Renderer| -> Result<Image> {
        let t = Instant::now();
        let img = renderer.render(&frames[i], &camera, opts)?;
        render_seconds += t.elapsed().as_secs_f64();
        Ok(img)
    };
    let (first, last) = (picks[0], picks[picks.len() - 1]);
    let first_img = render(first, renderer)?;
    let last_img = if last == first {
        first_img.clone()
    } else {
        render(last, renderer)?
    };
    let mut encode_seconds = 0.0;
    let t = Instant::now();
    let mut enc = anim::GifWriter::new(out, &[&first_img, &last_img])?;
    encode_seconds += t.elapsed().as_secs_f64();
    for &i in &picks {
        let img = if i == first {
            first_img.clone()
        } else if i == last {
            last_img.clone()
        } else {
            render(i, renderer)?
        };
        let t = Instant::now();
        enc.frame(&img, delay).context("GIF encoder")?;
        encode_seconds += t.elapsed().as_secs_f64();
    }
    let t = Instant::now();
    let out = enc.finish().context("GIF encoder")?;
    encode_seconds += t.elapsed().as_secs_f64();
    Ok((
        out,
        RenderStats {
            frames: picks.len(),
            render_seconds,
            encode_seconds,
        },
    ))
}

/// Mesa's Vulkan device-selection layer asks a Wayland compositor which GPU drives the display,
/// and prints an error when there is no display at all. Headless there is nothing to select, so
/// the layer is switched off (its own `NODEVICE_SELECT=1`) unless the user set it either way.
/// Call it first thing in a program, before any thread starts, and before [`Renderer::new`].
pub fn quiet_headless_vulkan() {
    let unset = |k: &str| std::env::var_os(k).is_none();
    if [
        "XDG_RUNTIME_DIR",
        "WAYLAND_DISPLAY",
        "DISPLAY",
        "NODEVICE_SELECT",
    ]
    .into_iter()
    .all(unset)
    {
        // SAFETY: the caller calls it first, on the main thread, before it or any library
        // starts another thread (see above), so nothing reads the environment concurrently.
        unsafe { std::env::set_var("NODEVICE_SELECT", "1") };
    }
}
