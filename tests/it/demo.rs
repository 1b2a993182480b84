//! `vgrasp demo`, the README's main command (issue 5): every output it lists is there and
//! readable.

use crate::{fails, vgrasp};

#[test]
fn demo_writes_everything_it_lists() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let out = vgrasp(d, &["demo", "--episodes", "1", "--out", "o"]);
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    if !out.status.success() && stderr.contains("no Vulkan/GL adapter") {
        assert_eq!(
            std::env::var("VGRASP_SKIP_GPU_TESTS").as_deref(),
            Ok("1"),
            "no render adapter: {stderr}\ninstall mesa-vulkan-drivers libvulkan1 (scripts/setup.sh does), or set VGRASP_SKIP_GPU_TESTS=1"
        );
        #[allow(clippy::print_stderr)]
        {
            eprintln!("skipped (VGRASP_SKIP_GPU_TESTS=1): {stderr}");
        }
        return;
    }
    assert!(out.status.success(), "demo failed:\n{stdout}\n{stderr}");
    for obj in ["sphere", "cube", "cylinder"] {
        assert!(stdout.contains(obj), "the table has {obj}:\n{stdout}");
    }
    assert!(
        !stderr.contains("XDG_RUNTIME_DIR"),
        "no loader noise: {stderr}"
    );
    for f in [
        "reference.json",
        "reference.png",
        "reference.bvh",
        "report.json",
        "eval.json",
        "grasp.png",
        "grasp.gif",
        "grasp.mcap",
    ] {
        let p = d.join("o").join(f);
        assert!(p.is_file(), "{f} is written");
        assert!(stdout.contains(f), "{f} is listed");
    }
    let png = image_size(&std::fs::read(d.join("o/grasp.png")).unwrap());
    assert_eq!(png, (640, 480));
    let gif = std::fs::read(d.join("o/grasp.gif")).unwrap();
    assert!(gif.starts_with(b"GIF89a"));
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("o/eval.json")).unwrap()).unwrap();
    assert_eq!(v.as_array().unwrap().len(), 3);
    // a bad input is an error naming it
    let e = fails(d, &["demo", "--input", "missing.json", "--out", "p"]);
    assert!(e.contains("missing.json"), "{e}");
}

fn image_size(png: &[u8]) -> (u32, u32) {
    assert_eq!(&png[1..4], b"PNG");
    let be = |i: usize| u32::from_be_bytes(png[i..i + 4].try_into().unwrap());
    (be(16), be(20))
}
