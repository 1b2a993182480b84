//! An absolute run path to libtorch beside the relative ones of `.cargo/config.toml`, so that a
//! `vgrasp` installed or copied elsewhere (`cargo install --path crates/vg-cli`, run from the
//! checkout so that its `.cargo/config.toml` applies) still finds the set-up's libtorch.

fn main() {
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    if let Ok(dir) = std::env::var("LIBTORCH") {
        let lib = std::path::Path::new(&dir).join("lib");
        println!("cargo:rustc-link-arg-bins=-Wl,-rpath,{}", lib.display());
    }
}
