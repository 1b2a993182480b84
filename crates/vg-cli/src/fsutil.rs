//! File helpers: atomic writes, hashing and settings files (the training library's, re-exported
//! for the binary's own calls).

pub use vg_train::util::{Staged, read_toml, sha256_file, write_atomic};
