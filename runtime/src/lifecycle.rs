//! The start of a loop process, in the one order master and slave share:
//! the stop flag before anything can block, the timer slack and real-time
//! knobs before the first wait (mlockall then covers every later mapping),
//! then the run's transport. Each binary's loop and report follow.

use crate::realtime::RealtimeArgs;
use crate::shutdown::StopFlag;
use crate::transport::Transport;
use crate::wire::RunId;
use tandem_cli::Failure;

/// A loop process ready to open its ports.
pub struct LoopProcess {
    pub stop: StopFlag,
    pub transport: Transport,
}

impl LoopProcess {
    /// `program` names the process in warnings and in the run's node list.
    pub fn start(program: &str, run_id: &RunId, realtime: &RealtimeArgs) -> Result<Self, Failure> {
        let stop = stop_flag()?;
        crate::clock::tighten_timer_slack();
        crate::realtime::apply(program, realtime);
        let transport = Transport::open(run_id, program)?;
        Ok(Self { stop, transport })
    }
}

/// SIGINT and SIGTERM handlers, or the failure every binary reports.
pub fn stop_flag() -> Result<StopFlag, Failure> {
    StopFlag::install().map_err(|e| Failure::runtime(format!("signal handlers: {e}")))
}
