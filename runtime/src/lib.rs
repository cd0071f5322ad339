//! The runtime of the Tandem loop processes: iceoryx2 services of a run and
//! its wire types, the absolute-deadline clock, loop statistics, the
//! counting allocator, signals, real-time knobs and the shared flags. The
//! math lives in `tandem`; this crate is what a process adds to run it.

pub mod alloc_count;
pub mod cli;
pub mod clock;
pub mod late_input;
pub mod lifecycle;
pub mod realtime;
pub mod shm_space;
pub mod shutdown;
pub mod stats;
pub mod stats_json;
pub mod sweep;
pub mod transport;
pub mod user_root;
pub mod wait;
pub mod wire;
