//! Fixed-layout samples exchanged over iceoryx2, and the service names of a run.
//!
//! The type names carry a version: a process built with another layout fails
//! to open the service instead of misreading bytes. The samples are also
//! `bytemuck::Pod` (checked at compile time: no padding), so the bridge
//! sends their bytes between hosts without serializing them.

use iceoryx2::prelude::*;

/// What a sample says of its tick, a bit each. Bits this build does not
/// name (a newer peer's) are kept as they came, never dropped.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable,
)]
#[repr(C)]
pub struct Flags(u32);

bitflags::bitflags! {
    impl Flags: u32 {
        /// The sample is the last of the run (the master's final tick).
        const FINAL = 1 << 0;
        /// A crossing of p2 = d2 happened in the step that led to this sample.
        const CROSSED = 1 << 1;
        /// The slave is in safe mode (its master is missing).
        const SAFE_MODE = 1 << 2;
        /// The slave's answer missed its deadline.
        const DEADLINE_MISS = 1 << 3;
        /// The slave saw a gap in the master's sequence before this sample.
        const GAP = 1 << 4;
        /// The master runs in lockstep: it waits for each answer, no pacing.
        const LOCKSTEP = 1 << 5;
        /// `--late-input hold`: this answer came more than one period after
        /// the master's sample, so the slave's plant held the previously
        /// applied v over its tick (as an actuator keeps its last command);
        /// `input` is still the v computed.
        const HELD = 1 << 6;
        /// Stats: the slave's object lies outside its gain's certificate
        /// (neither the plant the gain was made for nor in its box).
        const OUTSIDE_CERTIFICATE = 1 << 7;
        const _ = !0;
    }
}

pub const MASTER_SAMPLE_TYPE: &str = "tandem.MasterSample.v4";
pub const SLAVE_SAMPLE_TYPE: &str = "tandem.SlaveSample.v3";

/// The capacity of a sample's state and input vectors: the largest model
/// a model file may describe (`tandem::pwa`), so any model's samples have
/// one fixed layout.
pub use tandem::pwa::{MAX_INPUTS, MAX_STATES};

/// Which object a sample's vectors belong to: its model's fingerprint and
/// how many of the vectors' entries it uses. Master and slave on
/// different models refuse each other by it, naming both.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable,
)]
#[repr(C)]
pub struct ModelTag {
    /// The first 64 bits of [`tandem::pwa::PwaModel::fingerprint`].
    pub fingerprint: u64,
    pub states: u32,
    pub inputs: u32,
}

impl ModelTag {
    pub fn of(model: &tandem::pwa::PwaModel) -> Self {
        let digest = model.fingerprint();
        let hex = digest.trim_start_matches("sha256:");
        Self {
            fingerprint: u64::from_str_radix(&hex[..16], 16).expect("a sha256 in hex"),
            states: model.n_states() as u32,
            inputs: model.n_inputs() as u32,
        }
    }

    /// The paper's family at `config`'s plant.
    pub fn of_config(config: &tandem::Config) -> Self {
        Self::of(&tandem::pwa::PwaModel::of_plant(&tandem::Plant::new(
            config.plant,
        )))
    }

    /// `4 states, 1 input, model 5f0c…` for people.
    pub fn describe(&self) -> String {
        let plural = |n: u32, one: &str| format!("{n} {one}{}", if n == 1 { "" } else { "s" });
        format!(
            "{}, {}, model {:016x}",
            plural(self.states, "state"),
            plural(self.inputs, "input"),
            self.fingerprint
        )
    }

    fn states(&self) -> usize {
        (self.states as usize).min(MAX_STATES)
    }

    fn inputs(&self) -> usize {
        (self.inputs as usize).min(MAX_INPUTS)
    }
}

/// `values` in a vector of capacity `N`, zero beyond them.
pub fn padded<const N: usize>(values: &[f64]) -> [f64; N] {
    std::array::from_fn(|i| values.get(i).copied().unwrap_or(0.0))
}

/// The first `N` of `values`, zero where there are fewer: the paper's
/// object reads its 4 states and its one input so.
pub fn head<const N: usize>(values: &[f64]) -> [f64; N] {
    padded(values)
}
pub const STATS_SAMPLE_TYPE: &str = "tandem.StatsSample.v3";
pub const RECORDER_PROGRESS_TYPE: &str = "tandem.RecorderProgress.v1";

/// Which process a [`StatsSample`] is from.
pub const ROLE_MASTER: u32 = 1;
pub const ROLE_SLAVE: u32 = 2;
/// The master host's bridge: `latency` is the round trip (master publish ->
/// answer back on the master's host), `deadline_misses` the round trips
/// over one period, `cycles` the answers. A bit of its own, as the roles
/// are or-ed together where the recorder waits for final statistics.
pub const ROLE_BRIDGE: u32 = 4;

/// The process a [`StatsSample`] says it is from; another number (a build
/// with more roles) is none of them, never taken for one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    Master,
    Slave,
    Bridge,
}

impl Role {
    pub fn of(role: u32) -> Option<Self> {
        match role {
            ROLE_MASTER => Some(Self::Master),
            ROLE_SLAVE => Some(Self::Slave),
            ROLE_BRIDGE => Some(Self::Bridge),
            _ => None,
        }
    }
}

/// The master's state at tick `seq`.
#[derive(
    Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable,
)]
#[repr(C)]
#[type_name("tandem.MasterSample.v4")]
pub struct MasterSample {
    /// Tick number k (0-based, no gaps on the sender's side).
    pub seq: u64,
    /// Sim time t_k = k / rate (s).
    pub t: f64,
    /// CLOCK_MONOTONIC at publish (ns).
    pub publish_ns: u64,
    /// [`tandem::Config::scenario_id`] of the master's scenario, so a slave
    /// with another config refuses to pair with it.
    pub scenario: u64,
    /// Identity of this master's run (its start time): a restarted master
    /// is a new stream, and the slave resynchronizes on it.
    pub stream: u64,
    /// The model `state` and `input` belong to, and how much of them.
    pub model: ModelTag,
    /// x_k, `model.states` entries used (the paper's: [p1, v1, p2, v2]).
    pub state: [f64; MAX_STATES],
    /// u_k, held over [t_k, t_k + T), `model.inputs` entries used.
    pub input: [f64; MAX_INPUTS],
    /// The model's mode, from 1 (the paper's: 1 or 2).
    pub mode: u32,
    pub flags: Flags,
}

impl MasterSample {
    /// x_k: the entries of `state` the model uses.
    pub fn x(&self) -> &[f64] {
        &self.state[..self.model.states()]
    }

    /// u_k: the entries of `input` the model uses.
    pub fn u(&self) -> &[f64] {
        &self.input[..self.model.inputs()]
    }
}

/// The slave's answer to master tick `master_seq`.
#[derive(
    Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable,
)]
#[repr(C)]
#[type_name("tandem.SlaveSample.v3")]
pub struct SlaveSample {
    pub seq: u64,
    /// The master tick this sample answers.
    pub master_seq: u64,
    pub t: f64,
    /// The master sample's publish time (ns), so latency needs no join.
    pub master_publish_ns: u64,
    /// CLOCK_MONOTONIC when the master sample was taken (ns).
    pub receive_ns: u64,
    /// CLOCK_MONOTONIC at publish (ns).
    pub publish_ns: u64,
    /// The model `state`, `input` and `error` belong to.
    pub model: ModelTag,
    /// y_k, `model.states` entries used.
    pub state: [f64; MAX_STATES],
    /// v_k = u_k + K (y_k - x_k), held over [t_k, t_k + T).
    pub input: [f64; MAX_INPUTS],
    /// e_k = y_k - x_k.
    pub error: [f64; MAX_STATES],
    pub mode: u32,
    pub flags: Flags,
}

impl SlaveSample {
    /// y_k: the entries of `state` the model uses.
    pub fn y(&self) -> &[f64] {
        &self.state[..self.model.states()]
    }

    /// v_k: the entries of `input` the model uses.
    pub fn v(&self) -> &[f64] {
        &self.input[..self.model.inputs()]
    }

    /// e_k: the entries of `error` the model uses.
    pub fn e(&self) -> &[f64] {
        &self.error[..self.model.states()]
    }
}

/// Running statistics of one process, published once a second.
#[derive(
    Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable,
)]
#[repr(C)]
#[type_name("tandem.StatsSample.v3")]
pub struct StatsSample {
    /// [`ROLE_MASTER`], [`ROLE_SLAVE`] or [`ROLE_BRIDGE`].
    pub role: u32,
    pub flags: Flags,
    /// Sim time of the last cycle (s).
    pub t: f64,
    pub publish_ns: u64,
    pub cpu_ns: u64,
    pub wall_ns: u64,
    pub counters: crate::stats::Counters,
    /// Master: tick jitter. Slave: master publish -> slave publish.
    /// Bridge: the round trip on the master's host.
    pub latency: crate::stats::Percentiles,
}

impl StatsSample {
    /// The once-a-second sample of a loop's statistics for the stats
    /// service.
    pub fn of(stats: &crate::stats::LoopStats, flags: Flags) -> Self {
        let (cpu_ns, wall_ns) = stats.cpu.elapsed();
        Self {
            role: stats.role,
            flags,
            t: stats.last_t,
            publish_ns: crate::clock::monotonic_ns(),
            cpu_ns,
            wall_ns,
            counters: stats.counters,
            latency: stats.latency.summary(),
        }
    }
}

/// How far the recorder has written, so a lockstep master (and only a
/// lockstep master: real time never waits) can keep it in step.
#[derive(
    Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable,
)]
#[repr(C)]
#[type_name("tandem.RecorderProgress.v1")]
pub struct RecorderProgress {
    /// Master ticks written so far (the next expected master sequence).
    pub master_ticks: u64,
    pub publish_ns: u64,
}

#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum RunIdError {
    #[error("run id must be 1 to 48 characters, got {0}")]
    Length(usize),
    #[error("run id may hold only ASCII letters, digits, '-' and '_', got {0:?}")]
    Characters(String),
}

/// The namespace of one run: its iceoryx2 prefix and service names.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunId(String);

impl RunId {
    pub fn new(id: &str) -> Result<Self, RunIdError> {
        if id.is_empty() || id.len() > 48 {
            return Err(RunIdError::Length(id.len()));
        }
        if !id
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
        {
            return Err(RunIdError::Characters(id.to_string()));
        }
        Ok(Self(id.to_string()))
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The iceoryx2 global prefix, so concurrent runs share no resources.
    pub fn prefix(&self) -> String {
        format!("tandem_{}_", self.0)
    }

    pub fn master_service(&self) -> String {
        format!("tandem/{}/master/state", self.0)
    }

    pub fn slave_service(&self) -> String {
        format!("tandem/{}/slave/state", self.0)
    }

    pub fn master_event(&self) -> String {
        format!("tandem/{}/master/event", self.0)
    }

    pub fn slave_event(&self) -> String {
        format!("tandem/{}/slave/event", self.0)
    }

    pub fn recorder_progress_service(&self) -> String {
        format!("tandem/{}/recorder/progress", self.0)
    }

    pub fn stats_service(&self) -> String {
        format!("tandem/{}/stats", self.0)
    }
}

impl std::str::FromStr for RunId {
    type Err = RunIdError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::new(s)
    }
}

impl std::fmt::Display for RunId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flags_keep_their_wire_bits_and_pass_unknown_ones_through() {
        let named = [
            (Flags::FINAL, 1 << 0),
            (Flags::CROSSED, 1 << 1),
            (Flags::SAFE_MODE, 1 << 2),
            (Flags::DEADLINE_MISS, 1 << 3),
            (Flags::GAP, 1 << 4),
            (Flags::LOCKSTEP, 1 << 5),
            (Flags::HELD, 1 << 6),
            (Flags::OUTSIDE_CERTIFICATE, 1 << 7),
        ];
        for (flag, bit) in named {
            assert_eq!(flag.bits(), bit, "{flag:?}");
        }
        let from_a_newer_peer = Flags::from_bits_retain(1 << 31 | 1);
        assert!(from_a_newer_peer.contains(Flags::FINAL));
        assert_eq!(bytemuck::cast::<Flags, u32>(from_a_newer_peer), 1 << 31 | 1);
    }

    #[test]
    fn type_names_are_versioned() {
        assert_eq!(unsafe { MasterSample::type_name() }, MASTER_SAMPLE_TYPE);
        assert_eq!(unsafe { SlaveSample::type_name() }, SLAVE_SAMPLE_TYPE);
        assert_eq!(unsafe { StatsSample::type_name() }, STATS_SAMPLE_TYPE);
        assert_eq!(
            unsafe { RecorderProgress::type_name() },
            RECORDER_PROGRESS_TYPE
        );
    }

    #[test]
    fn a_role_is_one_of_three_and_nothing_else() {
        assert_eq!(Role::of(ROLE_MASTER), Some(Role::Master));
        assert_eq!(Role::of(ROLE_SLAVE), Some(Role::Slave));
        assert_eq!(Role::of(ROLE_BRIDGE), Some(Role::Bridge));
        for unknown in [0, 3, 8, u32::MAX] {
            assert_eq!(Role::of(unknown), None, "{unknown}");
        }
    }

    #[test]
    fn layouts_are_fixed() {
        assert_eq!(std::mem::size_of::<MasterSample>(), 160);
        assert_eq!(std::mem::size_of::<SlaveSample>(), 232);
    }

    #[test]
    fn a_sample_shows_only_what_its_model_uses() {
        let model =
            tandem::pwa::PwaModel::of_plant(&tandem::Plant::new(tandem::PlantParams::PAPER));
        let tag = ModelTag::of(&model);
        assert_eq!((tag.states, tag.inputs), (4, 1));
        assert!(
            model
                .fingerprint()
                .contains(&format!("{:016x}", tag.fingerprint))
        );
        assert_eq!(
            tag.describe(),
            format!("4 states, 1 input, model {:016x}", tag.fingerprint)
        );
        let sample = MasterSample {
            model: tag,
            state: padded(&[1.0, 2.0, 3.0, 4.0]),
            input: padded(&[5.0]),
            ..Default::default()
        };
        assert_eq!(sample.x(), &[1.0, 2.0, 3.0, 4.0]);
        assert_eq!(sample.u(), &[5.0]);
        assert_eq!(sample.state[4..], [0.0; 4]);
        assert_eq!(head::<4>(sample.x()), [1.0, 2.0, 3.0, 4.0]);
        let hostile = MasterSample {
            model: ModelTag {
                fingerprint: 0,
                states: u32::MAX,
                inputs: 99,
            },
            ..sample
        };
        assert_eq!(
            hostile.x().len(),
            MAX_STATES,
            "a count off the wire is capped"
        );
        assert_eq!(hostile.u().len(), MAX_INPUTS);
    }

    #[test]
    fn run_ids_are_checked() {
        assert!(RunId::new("run-1_a").is_ok());
        assert_eq!(RunId::new(""), Err(RunIdError::Length(0)));
        assert!(matches!(RunId::new("a/b"), Err(RunIdError::Characters(_))));
        let id = RunId::new("x").unwrap();
        assert_ne!(id.master_service(), id.slave_service());
        assert_eq!(id.prefix(), "tandem_x_");
    }
}
