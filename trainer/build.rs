//! Finds the MuJoCo shared library that `cargo xtask setup` installs (in
//! `HGR_MUJOCO_LIB_DIR`, which the workspace's `.cargo/config.toml` sets), adds its folder to
//! the linker's search path (mujoco-rs links the stand-in `mujoco-link/libmujoco.so`, a
//! linker script naming `libmujoco.so.3.17.0`) and records it as the rpath of every binary
//! of this package (the CLI, tests, benches), so that they run without `LD_LIBRARY_PATH`.
//!
//! Before set-up, this is the build script that stops the build, with the message to run
//! `cargo xtask setup` (mujoco-rs's own check passes on the stand-in).
use std::path::Path;

/// The file `cargo xtask setup` installs.
const LIBRARY: &str = "libmujoco.so.3.17.0";

fn fail(message: &str) -> ! {
    println!("cargo::error={message}");
    std::process::exit(1);
}

fn main() {
    // Without the `ant` feature nothing links MuJoCo.
    if std::env::var_os("CARGO_FEATURE_ANT").is_none() {
        return;
    }
    println!("cargo::rerun-if-env-changed=HGR_MUJOCO_LIB_DIR");
    let Some(dir) = std::env::var_os("HGR_MUJOCO_LIB_DIR") else {
        fail(
            "HGR_MUJOCO_LIB_DIR is not set (the workspace's .cargo/config.toml sets it): build \
             inside the hgr workspace, after running `cargo xtask setup`",
        );
    };
    let dir = Path::new(&dir);
    let lib = dir.join(LIBRARY);
    println!("cargo::rerun-if-changed={}", lib.display());
    if !lib.is_file() {
        fail(&format!(
            "MuJoCo 3.17.0 is not installed ({} not found): run `cargo xtask setup` first",
            lib.display()
        ));
    }
    println!("cargo::rustc-link-search=native={}", dir.display());
    println!("cargo::rustc-link-arg=-Wl,-rpath,{}", dir.display());
}
