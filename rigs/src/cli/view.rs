//! `rig view RUN_DIR|TRACE.rrd [--web] [--bind ADDR]`: opens a recording in
//! the Rerun viewer: a native window where one can open, or (`--web`, or no
//! display) the web viewer served over HTTP for a browser, here or on
//! another machine (`--bind 0.0.0.0`). Runs until the viewer is closed or
//! Ctrl-C, then ends the viewer ([`rig_run::rerun_viewer`]).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;

use rig_run::error::bad;
use rig_run::rerun_viewer::{Start, Ui, Viewer};

#[derive(Args, Debug, Clone)]
pub struct ViewArgs {
    /// A run folder (its trace.rrd) or an .rrd file.
    pub path: PathBuf,
    /// Serve the web viewer over HTTP (print its address) instead of a window.
    #[arg(long)]
    pub web: bool,
    /// Address to listen on; 0.0.0.0 for a browser on another machine.
    #[arg(long, default_value = "127.0.0.1")]
    pub bind: String,
}

pub fn view(a: ViewArgs) -> anyhow::Result<ExitCode> {
    let file = if a.path.is_dir() {
        a.path.join("trace.rrd")
    } else {
        a.path.clone()
    };
    if !file.is_file() {
        return Err(bad(format!("{}: no such recording", file.display())));
    }
    if a.bind.parse::<std::net::IpAddr>().is_err() {
        return Err(bad(format!("--bind {}: not an IP address", a.bind)));
    }
    hil_bus::shutdown::install()?;
    let file = file.canonicalize()?;
    let viewer = Viewer::start(&Start {
        ui: if a.web { Ui::Web } else { Ui::Auto },
        bind: a.bind.clone(),
        file: Some(file.clone()),
    })?;
    println!("{} ({}); Ctrl-C ends it", viewer.banner(), file.display());
    viewer.wait();
    Ok(ExitCode::SUCCESS)
}
