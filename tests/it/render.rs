//! `vgrasp render`: a golden image, the PNG and GIF outputs, and argument errors.
//!
//! Rendering needs a Vulkan or GL adapter (llvmpipe from `mesa-vulkan-drivers libvulkan1` on a
//! CPU-only machine, installed by `scripts/setup.sh`). Without one these tests fail, naming what
//! to install, unless `VGRASP_SKIP_GPU_TESTS=1` is set.

use std::path::{Path, PathBuf};

use crate::{fails, root, vgrasp};

/// The golden scene: the committed reference (a copy of the bundled sphere grasp, so that
/// re-making the bundled assets does not move it) played through the physics by the tracking
/// controller onto a cylinder (no placement noise), its last step, three-quarter view. No
/// trained policy is involved.
const GOLDEN: &str = "tests/golden/track-cylinder-160x120.png";
const GOLDEN_ARGS: &[&str] = &[
    "render",
    "--reference",
    "tests/golden/track-reference.json",
    "--object",
    "cylinder",
    "--lambda",
    "0.75",
    "--jitter",
    "0",
    "--size",
    "160x120",
];

/// Tolerances of the golden comparison (8-bit channels): the mean absolute difference over all
/// channels, and the share of pixels whose largest channel difference exceeds `OFF`.
const MEAN_ABS: f64 = 1.5;
const OFF: u8 = 48;
const OFF_SHARE: f64 = 0.01;

/// Runs `vgrasp render ARGS` in `cwd`. `None` when there is no render adapter and
/// `VGRASP_SKIP_GPU_TESTS=1`; a panic naming what to install when there is none otherwise.
fn render(cwd: &Path, args: &[&str]) -> Option<String> {
    let out = vgrasp(cwd, args);
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    if !out.status.success() && err.contains("no Vulkan/GL adapter") {
        if std::env::var("VGRASP_SKIP_GPU_TESTS").as_deref() == Ok("1") {
            #[allow(clippy::print_stderr)]
            {
                eprintln!("skipped (VGRASP_SKIP_GPU_TESTS=1): {err}");
            }
            return None;
        }
        panic!(
            "no render adapter: {err}\ninstall mesa-vulkan-drivers libvulkan1 (scripts/setup.sh \
             does), or set VGRASP_SKIP_GPU_TESTS=1 to skip the rendering tests"
        );
    }
    assert!(out.status.success(), "vgrasp {args:?} failed:\n{err}");
    Some(err)
}

/// Decodes a PNG to 8-bit RGBA.
fn read_png(p: &Path) -> (u32, u32, Vec<u8>) {
    let mut dec = png::Decoder::new(std::io::BufReader::new(
        std::fs::File::open(p).unwrap_or_else(|e| panic!("{}: {e}", p.display())),
    ));
    dec.set_transformations(png::Transformations::EXPAND);
    let mut r = dec.read_info().unwrap();
    let mut buf = vec![0; r.output_buffer_size().unwrap()];
    let info = r.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgba, "{}", p.display());
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

fn write_png(p: &Path, w: u32, h: u32, rgba: &[u8]) {
    let mut enc = png::Encoder::new(std::fs::File::create(p).unwrap(), w, h);
    enc.set_color(png::ColorType::Rgba);
    enc.set_depth(png::BitDepth::Eight);
    enc.write_header().unwrap().write_image_data(rgba).unwrap();
}

/// How far `actual` is from `golden`: (mean absolute difference, share of pixels off by more
/// than `OFF`) and a diff image (black where equal, brighter where they differ; red over `OFF`).
fn compare(actual: &[u8], golden: &[u8]) -> (f64, f64, Vec<u8>) {
    let (mut sum, mut off) = (0u64, 0usize);
    let mut diff = Vec::with_capacity(actual.len());
    for (a, g) in actual.chunks_exact(4).zip(golden.chunks_exact(4)) {
        let d: Vec<u8> = a.iter().zip(g).map(|(x, y)| x.abs_diff(*y)).collect();
        sum += d[..3].iter().map(|&x| u64::from(x)).sum::<u64>();
        let worst = *d[..3].iter().max().unwrap();
        if worst > OFF {
            off += 1;
            diff.extend([255, 0, 0, 255]);
        } else {
            let v = worst.saturating_mul(4);
            diff.extend([v, v, v, 255]);
        }
    }
    let pixels = actual.len() / 4;
    (
        sum as f64 / (3 * pixels) as f64,
        off as f64 / pixels as f64,
        diff,
    )
}

#[test]
fn golden_image_of_a_tracked_grasp() {
    let dir = tempfile::tempdir().unwrap();
    let actual = dir.path().join("actual.png");
    let mut args = GOLDEN_ARGS.to_vec();
    let out = actual.to_str().unwrap();
    args.extend(["-o", out]);
    if render(&root(), &args).is_none() {
        return;
    }
    let golden = root().join(GOLDEN);
    if std::env::var("VGRASP_UPDATE_GOLDEN").as_deref() == Ok("1") {
        std::fs::copy(&actual, &golden).unwrap();
        #[allow(clippy::print_stderr)]
        {
            eprintln!("updated {}", golden.display());
        }
        return;
    }
    assert!(
        golden.is_file(),
        "{} is missing: make it with VGRASP_UPDATE_GOLDEN=1 cargo test -p vg-cli --test it render",
        golden.display()
    );
    let (w, h, a) = read_png(&actual);
    let (gw, gh, g) = read_png(&golden);
    assert_eq!((w, h), (160, 120));
    assert_eq!((w, h), (gw, gh), "the golden image's size");
    let (mean, share, diff) = compare(&a, &g);
    if mean > MEAN_ABS || share > OFF_SHARE {
        let keep = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("render-golden");
        std::fs::create_dir_all(&keep).unwrap();
        let (ka, kd) = (keep.join("actual.png"), keep.join("diff.png"));
        std::fs::copy(&actual, &ka).unwrap();
        write_png(&kd, w, h, &diff);
        panic!(
            "the render differs from {}: mean |diff| {mean:.2} (at most {MEAN_ABS}), {:.2} % of \
             pixels off by more than {OFF} (at most {:.0} %).\nactual: {}\ndiff: {}\nIf the change \
             is intended: VGRASP_UPDATE_GOLDEN=1 cargo test -p vg-cli --test it render",
            golden.display(),
            100.0 * share,
            100.0 * OFF_SHARE,
            ka.display(),
            kd.display()
        );
    }
}

/// `N` in "..., N steps" of the first report line.
fn steps(stderr: &str) -> usize {
    let line = stderr.lines().next().unwrap_or_default();
    let words: Vec<&str> = line.split_whitespace().collect();
    let at = words
        .iter()
        .position(|w| *w == "steps")
        .expect("a step count");
    words[at - 1].parse().unwrap()
}

#[test]
fn png_and_gif_decode_with_their_sizes_and_frames() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let reference = root().join("tests/golden/track-reference.json");
    let reference = reference.to_str().unwrap();
    let base = ["render", "--reference", reference, "--object", "cube"];
    let png_args = [
        &base[..],
        &["--size", "96x64", "--view", "side", "--frame", "10"],
    ]
    .concat();
    let Some(err) = render(d, &[&png_args[..], &["-o", "one.png"]].concat()) else {
        return;
    };
    assert!(err.contains("wrote") && err.contains("one.png"), "{err}");
    assert!(err.contains("ms a frame"), "{err}");
    let (w, h, rgba) = read_png(&d.join("one.png"));
    assert_eq!((w, h), (96, 64));
    // not blank: the scene has many colours
    let distinct: std::collections::HashSet<&[u8]> = rgba.chunks_exact(4).collect();
    assert!(distinct.len() > 50, "{} colours", distinct.len());

    let every = 20;
    let gif_args = [
        &base[..],
        &[
            "--size",
            "80x60",
            "--view",
            "top",
            "--every",
            "20",
            "--no-reference-overlay",
        ],
    ]
    .concat();
    let err = render(d, &[&gif_args[..], &["-o", "ep.gif"]].concat()).unwrap();
    let n = steps(&err);
    // steps 0, 20, 40, ... and the last one
    let want = (0..=n).step_by(every).count() + usize::from(!n.is_multiple_of(every));
    let mut opts = gif::DecodeOptions::new();
    opts.set_color_output(gif::ColorOutput::RGBA);
    let mut dec = opts
        .read_info(std::fs::File::open(d.join("ep.gif")).unwrap())
        .unwrap();
    assert_eq!((dec.width(), dec.height()), (80, 60));
    let mut frames = 0;
    while let Some(f) = dec.read_next_frame().unwrap() {
        assert!(f.delay >= 2, "a real frame delay");
        frames += 1;
    }
    assert_eq!(frames, want, "frames of a {n}-step episode, every {every}");
    // nothing but the two outputs is left behind
    let mut names: Vec<String> = std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["ep.gif", "one.png"]);
}

/// Asserts that `d` is still empty.
fn nothing_written(d: &Path, what: &str) {
    let left: Vec<_> = std::fs::read_dir(d).unwrap().collect();
    assert!(left.is_empty(), "{what} left files: {left:?}");
}

#[test]
fn bad_arguments_are_clear_errors_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for bad in ["-1", "0", "nan"] {
        let err = fails(d, &["render", "--lambda", bad, "-o", "x.png"]);
        assert!(err.contains("--lambda") && err.contains("> 0"), "{err}");
        nothing_written(d, "a bad --lambda");
    }
    // clap's own error (exit 2) lists the presets
    let out = vgrasp(d, &["render", "--view", "diagonal", "-o", "x.png"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(
        err.contains("diagonal") && err.contains("three-quarter") && err.contains("side"),
        "{err}"
    );
    nothing_written(d, "an unknown --view");
    for (args, says) in [
        (&["-o", "x.jpg"][..], "unknown image format"),
        (&["--frame", "3", "-o", "x.gif"][..], "--frame"),
        (&["--every", "3", "-o", "x.png"][..], "--every"),
        (&["--every", "0", "-o", "x.gif"][..], "--every"),
        (&["--object", "torus", "-o", "x.png"][..], "torus"),
        (&["-o", "missing/x.png"][..], "does not exist"),
    ] {
        let err = fails(d, &[&["render"][..], args].concat());
        assert!(err.contains(says), "{args:?}: {err}");
        nothing_written(d, &format!("{args:?}"));
    }
    let out = vgrasp(d, &["render", "--size", "640by480", "-o", "x.png"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("WIDTHxHEIGHT"),
        "{err}"
    );
    nothing_written(d, "a bad --size");
}
