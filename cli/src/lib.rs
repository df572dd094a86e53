//! What the two command lines of radar-ism share: `radar-ism` (this package's binary, the
//! user's commands) and `radar-ism-lab` (reproduction and research). The flags several
//! commands take ([`args`]), the report on standard output ([`report`](mod@report)), progress bars
//! ([`progress`]), the files commands read ([`inputs`]), the charts ([`plots`]) and the exit
//! status of a failed run ([`exit_code`]). Native only: the library's wasm build has none of it.
#![warn(missing_docs)]

pub mod args;
pub mod inputs;
pub mod plots;
pub mod progress;
pub mod report;

use radar_ism::Result;
use radar_ism::error::Fault;
use std::process::ExitCode;

/// The exit status of a command's result, its error said on standard error first. sysexits(3):
/// a bad argument is a usage error (as clap's own, 2), bad input is EX_DATAERR (65), a failed
/// file or stream EX_IOERR (74).
pub fn exit_code(result: Result<()>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            radar_ism::note!("error: {e}");
            ExitCode::from(match e.fault() {
                Fault::Caller => 2,
                Fault::Data => 65,
                Fault::Environment => 74,
            })
        }
    }
}
