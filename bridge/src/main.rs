//! `tandem-bridge`: one per host, it relays a run's iceoryx2 services over
//! Zenoh so master and slave can run on different machines, unchanged, with
//! their local path still zero-copy shared memory.

mod frame;
mod net;
mod relay;

use clap::Parser;
use std::path::PathBuf;
use std::sync::Arc;
use tandem_cli::{Exit, Failure, run_main};
use tandem_runtime::wire::RunId;

#[derive(Parser)]
#[command(
    name = "tandem-bridge",
    version,
    about = "Relay a Tandem run between two hosts over Zenoh",
    after_help = Exit::help(&[Exit::Ok, Exit::Runtime, Exit::Usage]),
)]
struct Args {
    /// Which host this is: the master's, or the slave's (and recorder's).
    #[arg(long, value_enum)]
    side: net::Side,
    /// The local run (iceoryx2 prefix and services), as the processes here use it.
    #[arg(long, default_value = "default")]
    run_id: String,
    /// The run's name on the network; both bridges must use the same
    /// (default: the run id).
    #[arg(long)]
    key: Option<String>,
    /// Zenoh endpoint to listen on, tcp/HOST:PORT (repeatable).
    #[arg(long)]
    listen: Vec<String>,
    /// Zenoh endpoint of the other host's bridge, tcp/HOST:PORT (repeatable).
    #[arg(long)]
    connect: Vec<String>,
    /// A Zenoh config file (JSON5); --listen and --connect apply on top.
    #[arg(long)]
    zenoh_config: Option<PathBuf>,
    /// Slave's host: how many local subscribers of master samples (the
    /// slave, and the recorder if any) to wait for before the master starts.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..=64))]
    wait_subscribers: u64,
    /// Write the bridge's figures (frames, round trip, CPU) as JSON here.
    #[arg(long)]
    stats_json: Option<PathBuf>,
    /// Once samples have passed, stop after this long without any (s).
    #[arg(long, default_value_t = 5.0, value_parser = tandem_runtime::cli::timeout_seconds)]
    idle_timeout: f64,
}

fn main() -> std::process::ExitCode {
    run_main("tandem-bridge", || bridge(Args::parse()))
}

fn bridge(args: Args) -> Result<(), Failure> {
    let run = RunId::new(&args.run_id).map_err(|e| Failure::usage(format!("--run-id: {e}")))?;
    let key = args.key.clone().unwrap_or_else(|| args.run_id.clone());
    RunId::new(&key).map_err(|e| Failure::usage(format!("--key: {e}")))?;
    let endpoints = tandem_bridge::session::Endpoints {
        listen: args.listen.clone(),
        connect: args.connect.clone(),
        config: args.zenoh_config.clone(),
    };
    let stop = tandem_runtime::lifecycle::stop_flag()?;
    let net = Arc::new(net::Net::open(args.side, &key, &endpoints)?);
    eprintln!(
        "tandem-bridge: {:?} side of run {} as tandem/{key}/** (listen {:?}, connect {:?})",
        args.side, args.run_id, args.listen, args.connect
    );
    let state = Arc::new(relay::RunState::new(stop));
    let options = Arc::new(relay::Options {
        side: args.side,
        run,
        idle_timeout_ns: (args.idle_timeout * 1e9) as u64,
        wait_subscribers: args.wait_subscribers as usize,
    });
    let figures = relay::run(options, net, state)?;
    let round_trip = match &figures.round_trip_us {
        Some(p) => format!("; round trip master publish -> answer back (this host's clock) {p}"),
        None => String::new(),
    };
    eprintln!(
        "tandem-bridge: run over: {} frames out, {} in{round_trip}; CPU {:.1} %",
        figures.frames_out, figures.frames_in, figures.cpu_percent
    );
    if let Some(path) = &args.stats_json {
        let text = serde_json::to_string_pretty(&figures).expect("figures serialize");
        std::fs::write(path, text)
            .map_err(|e| Failure::runtime(format!("--stats-json {}: {e}", path.display())))?;
    }
    Ok(())
}
