//! Lets doctests find libtorch at run time.
//!
//! Rustdoc links each doctest into a temporary folder, so the `$ORIGIN`-relative rpath that
//! `.cargo/config.toml` gives every other binary cannot reach `.venv/libtorch/lib` from there.
//! This adds the absolute libtorch `lib/` folder (from `LIBTORCH`, which `.cargo/config.toml`
//! sets to an absolute path) to the rpath of this package's own test and doctest binaries.

fn main() {
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    if let Some(dir) = std::env::var_os("LIBTORCH") {
        let lib = std::path::Path::new(&dir).join("lib");
        println!("cargo:rustc-link-arg=-Wl,-rpath,{}", lib.display());
    }
}
