//! The `radar-ism` command line: thin wrappers that parse arguments and call the library.

#[cfg(not(target_arch = "wasm32"))]
mod cli;

#[cfg(not(target_arch = "wasm32"))]
fn main() -> std::process::ExitCode {
    radar_ism::process::retain_freed_memory();
    cli::main()
}

#[cfg(target_arch = "wasm32")]
fn main() {}
