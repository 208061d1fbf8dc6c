//! Finds the MuJoCo shared library that `cargo xtask setup` installs, and records its folder
//! as the rpath of every binary of this package (the CLI, tests, benches), so that they run
//! without `LD_LIBRARY_PATH`.
use std::path::Path;

fn main() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    let Some(dir) = std::env::var_os("MUJOCO_DYNAMIC_LINK_DIR") else {
        panic!(
            "MUJOCO_DYNAMIC_LINK_DIR is not set (the workspace's .cargo/config.toml sets it): \
             build inside the hgr workspace, after running `cargo xtask setup`"
        );
    };
    let dir = Path::new(&dir);
    let lib = dir.join("libmujoco.so");
    if !lib.is_file() {
        panic!(
            "the MuJoCo shared library is missing ({} not found): run `cargo xtask setup` first",
            lib.display()
        );
    }
    println!("cargo::rerun-if-changed={}", lib.display());
    println!("cargo::rustc-link-arg=-Wl,-rpath,{}", dir.display());
}
