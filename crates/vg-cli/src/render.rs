//! `vgrasp render`: an episode rendered offscreen (vg-viz's wgpu renderer) to a PNG (one
//! frame) or a GIF (the episode), written atomically.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use vg_env::SceneState;
pub use vg_viz::render::{RenderOptions, RenderStats, Renderer, View, quiet_headless_vulkan};

use crate::fsutil::Staged;
use vg_train::{Driver, load_policy};
use vg_train::{RunConfig, evaluate};

/// Gain of the tracking controller that plays a `--reference` through the physics, 1/s.
const TRACK_GAIN: f64 = 8.0;

/// A render written to a file: what it took ([`vg_viz::render::RenderStats`]) and where it went.
#[derive(Debug, Clone)]
pub struct Written {
    /// What the render took (encoding includes writing the file).
    pub stats: RenderStats,
    /// Where it was written.
    pub path: PathBuf,
}

/// Renders `scene` (framed on itself) and writes it to `dest` as a PNG, atomically.
pub fn render_png(
    renderer: &mut Renderer,
    scene: &SceneState,
    opts: &RenderOptions,
    dest: &Path,
) -> Result<Written> {
    let camera = vg_viz::render::frame_camera(std::slice::from_ref(scene), opts);
    let t = Instant::now();
    let img = renderer.render(scene, &camera, opts)?;
    let render_seconds = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let staged = Staged::with_bytes(dest, &img.to_png()?)?;
    let path = staged.commit()?;
    Ok(Written {
        stats: RenderStats {
            frames: 1,
            render_seconds,
            encode_seconds: t.elapsed().as_secs_f64(),
        },
        path,
    })
}

/// Renders every `every`-th frame of `frames` (the last one always included) with one camera
/// framing them all, and writes them to `dest` as a looping GIF ([`vg_viz::render::write_gif`]),
/// atomically.
pub fn render_gif(
    renderer: &mut Renderer,
    frames: &[SceneState],
    every: usize,
    opts: &RenderOptions,
    dest: &Path,
) -> Result<Written> {
    let write_err = || format!("{}: cannot write", dest.display());
    let staged = Staged::new(dest)?;
    let file = std::fs::File::create(staged.path()).with_context(write_err)?;
    let (mut out, stats) =
        vg_viz::render::write_gif(renderer, frames, every, opts, BufWriter::new(file))?;
    let t = Instant::now();
    out.flush().with_context(write_err)?;
    out.get_ref().sync_all().with_context(write_err)?;
    drop(out);
    let encode_seconds = stats.encode_seconds + t.elapsed().as_secs_f64();
    Ok(Written {
        stats: RenderStats {
            encode_seconds,
            ..stats
        },
        path: staged.commit()?,
    })
}

/// An image size, `WIDTHxHEIGHT`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Size {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
}

impl std::str::FromStr for Size {
    type Err = String;
    fn from_str(s: &str) -> Result<Size, String> {
        let bad = || format!("expected WIDTHxHEIGHT in pixels, e.g. 640x480, got {s:?}");
        let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
        let (width, height) = (
            w.trim().parse::<u32>().map_err(|_| bad())?,
            h.trim().parse::<u32>().map_err(|_| bad())?,
        );
        if width == 0 || height == 0 || width > 8192 || height > 8192 {
            return Err(format!("each side must be 1 to 8192 pixels, got {s:?}"));
        }
        Ok(Size { width, height })
    }
}

/// Arguments of `vgrasp render`.
#[derive(Debug, Args)]
pub struct RenderArgs {
    /// The policy driving the hand (default: the bundled policy) and the episode.
    #[command(flatten)]
    pub episode: crate::learn::EpisodeArgs,
    /// Play this reference motion through the physics instead of a policy (a proportional
    /// tracker, gain 8/s); without it the policy runs on its own reference.
    #[arg(long, conflicts_with_all = ["run", "policy"])]
    pub reference: Option<PathBuf>,
    /// Camera preset.
    #[arg(long, value_enum, default_value_t = View::ThreeQuarter)]
    pub view: View,
    /// Image size, WIDTHxHEIGHT pixels.
    #[arg(long, default_value = "640x480")]
    pub size: Size,
    /// PNG only: the step to render (0 is the reset; default: the last, the grasp).
    #[arg(long, conflicts_with = "every")]
    pub frame: Option<usize>,
    /// GIF only: keep every K-th step (the last is always kept). Default 1.
    #[arg(long)]
    pub every: Option<usize>,
    /// Leave out the red reference hand.
    #[arg(long)]
    pub no_reference_overlay: bool,
    /// Draw a mesh object's collision hulls (its convex decomposition) instead of its surface.
    #[arg(long)]
    pub show_hulls: bool,
    /// Output image: .png (one frame) or .gif (the episode).
    #[arg(short, long)]
    pub output: PathBuf,
}

/// The output formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Format {
    Png,
    Gif,
}

/// Runs `vgrasp render`.
pub fn run(args: &RenderArgs) -> Result<()> {
    quiet_headless_vulkan();
    // every argument is checked before anything runs or is written
    let ext = args
        .output
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase());
    let format = match ext.as_deref() {
        Some("png") => Format::Png,
        Some("gif") => Format::Gif,
        _ => bail!(
            "{}: unknown image format (expected a .png or .gif file name)",
            args.output.display()
        ),
    };
    if format == Format::Gif && args.frame.is_some() {
        bail!("--frame picks the frame of a PNG; a GIF has the whole episode (see --every)");
    }
    if format == Format::Png && args.every.is_some() {
        bail!("--every subsamples a GIF; a PNG has one frame (see --frame)");
    }
    let every = args.every.unwrap_or(1);
    if every == 0 {
        bail!("--every must be at least 1");
    }
    if !(args.episode.lambda.is_finite() && args.episode.lambda > 0.0) {
        bail!("--lambda must be a number > 0, got {}", args.episode.lambda);
    }
    if !(args.episode.jitter.is_finite() && args.episode.jitter >= 0.0) {
        bail!(
            "--jitter must be a distance >= 0 in metres, got {}",
            args.episode.jitter
        );
    }
    if let Some(dir) = args.output.parent().filter(|p| !p.as_os_str().is_empty())
        && !dir.is_dir()
    {
        bail!(
            "{}: the folder {} does not exist",
            args.output.display(),
            dir.display()
        );
    }

    let loaded = match &args.reference {
        Some(_) => None,
        None => Some(load_policy(
            args.episode.run.as_deref(),
            args.episode.policy.as_deref(),
        )?),
    };
    let mut cfg = match &loaded {
        Some(l) => l.config.clone(),
        // tracking commands the joint velocities itself: the paper's velocity actions, not
        // a correction on the reference's feedforward
        None => {
            let mut cfg = RunConfig::default();
            cfg.env.action_mode = vg_env::ActionMode::Velocity;
            cfg
        }
    };
    // a policy plays on its own reference; --reference alone is tracked
    let reference = match &loaded {
        Some(l) => l.reference(None, false)?.reference,
        None => vg_train::Reference::read(args.reference.as_deref().expect("no policy"))?,
    };
    let hand = args
        .episode
        .hand
        .clone()
        .unwrap_or_else(|| cfg.hand.clone());
    let driver = match &loaded {
        Some(l) => l.driver(),
        None => Driver::Track { gain: TRACK_GAIN },
    };
    vg_train::hand_spec(&hand)?;
    let kind = crate::learn::object_kind(&args.episode.object, &args.episode.mesh, &mut cfg.env)?;

    let source = match (&loaded, &args.reference) {
        (Some(l), _) => format!("policy {}", l.path.display()),
        (None, Some(r)) => format!("reference {} (tracked)", r.display()),
        (None, None) => unreachable!("a policy when there is no reference"),
    };

    let t = Instant::now();
    let mut renderer = Renderer::new()?;
    let init = t.elapsed().as_secs_f64();
    let case = args.episode.one_episode(&cfg.env, &hand, &reference, kind);
    let (_, runs) = evaluate(&case, &driver, &source, true)?;
    let episode = runs.into_iter().next().context("one episode")?;
    let frames = &episode.frames;
    let opts = RenderOptions {
        width: args.size.width,
        height: args.size.height,
        view: args.view,
        reference_overlay: !args.no_reference_overlay,
        show_hulls: args.show_hulls,
    };
    let written = match format {
        Format::Png => {
            let last = frames.len() - 1;
            let i = args.frame.unwrap_or(last);
            if i > last {
                bail!("--frame {i}: the episode has steps 0 to {last}");
            }
            render_png(&mut renderer, &frames[i], &opts, &args.output)?
        }
        Format::Gif => render_gif(&mut renderer, frames, every, &opts, &args.output)?,
    };
    #[allow(clippy::print_stderr)]
    {
        eprintln!(
            "{source}, {} lambda {}, hand {hand}: Sim {:.1} %, {} steps",
            kind.name(),
            args.episode.lambda,
            100.0 * episode.info.sim,
            frames.len() - 1,
        );
        eprintln!(
            "rendered {} frame{} at {}x{} ({} view, {}x MSAA) on {}: {:.1} ms a frame \
             (device set-up {:.2} s, encoding {:.2} s); wrote {}",
            written.stats.frames,
            if written.stats.frames == 1 { "" } else { "s" },
            opts.width,
            opts.height,
            opts.view,
            renderer.samples(),
            renderer.adapter(),
            1e3 * written.stats.seconds_per_frame(),
            init,
            written.stats.encode_seconds,
            written.path.display()
        );
    }
    Ok(())
}
