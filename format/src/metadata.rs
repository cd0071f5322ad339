//! The names of a recording's metadata records and of their entries: the
//! recorder writes them, `report`, the soak and the chaos test read them.

/// The run: versions, run id, scenario, rate, sample types.
pub const RUN: &str = "tandem";
/// The gain: K, method, certified decay rate, plant fingerprint, origin.
pub const GAINS: &str = "tandem.gains";
/// The recorder's own counts, written last: a file that has it is complete.
pub const RECORDER: &str = "tandem.recorder";
/// A replay's (`tandem-recorder replay`): the recording it replays, that
/// one's gain, the gain it was replayed under and the safe input assumed.
pub const REPLAY: &str = "tandem.replay";
pub const REPLAY_SOURCE: &str = "source";
pub const REPLAY_SOURCE_GAIN: &str = "source_gain";
pub const REPLAY_GAIN: &str = "gain";
pub const REPLAY_SAFE_INPUT: &str = "safe_input";

/// A recording split into files of a set duration (the recorder's
/// `--split-seconds`), so that no writer's index grows with the run: each
/// part after the first has this record, naming the first part.
pub const PART: &str = "tandem.part";
pub const PART_INDEX: &str = "index";
pub const PART_FIRST: &str = "first";
/// The recording's own id, made when its first part is created: in every
/// part's [`PART`] record and every [`NEXT_PART`] record, so a part of
/// another recording is told apart even under the same run id.
pub const PART_RECORDING: &str = "recording";
/// Written last in every part but the last: the next part's file name, in
/// the same directory. The readers follow it and judge the parts as one run.
pub const NEXT_PART: &str = "tandem.next_part";
pub const NEXT_PART_FILE: &str = "file";
pub const NEXT_PART_RECORDING: &str = PART_RECORDING;

/// Entries of [`RUN`].
pub const RUN_VERSION: &str = "version";
pub const RUN_ID: &str = "run_id";
/// The config's scenario id at the recorded rate, 16 hex digits.
pub const RUN_SCENARIO_ID: &str = "scenario_id";
pub const RUN_RATE_HZ: &str = "rate_hz";
pub const RUN_PLANT_FINGERPRINT: &str = "plant_fingerprint";
/// The config as TOML, as the run used it.
pub const RUN_CONFIG: &str = "config";
pub const RUN_MASTER_SAMPLE_TYPE: &str = "master_sample_type";
pub const RUN_SLAVE_SAMPLE_TYPE: &str = "slave_sample_type";

/// Entries of [`GAINS`].
/// K by rows, one per input, of any model: `[[k11, k12, ...], ...]` (the
/// paper's one row too; recordings before 2026-12-22 wrote its row alone).
pub const GAIN_K: &str = "K";
pub const GAIN_METHOD: &str = "method";
pub const GAIN_CERTIFIED_DECAY_RATE: &str = "certified_decay_rate";
/// The box the gain was certified on (`m1=100:100,...,k=5:10,...`), if any.
pub const GAIN_CERTIFIED_BOX: &str = "certified_box";
/// The plant the gain was made for.
pub const GAIN_PLANT_FINGERPRINT: &str = "plant_fingerprint";
/// Where the gain came from (a preset, a file, a synthesis).
pub const GAIN_ORIGIN: &str = "origin";
/// `true` when the config's object is the gain's plant or in its box.
pub const GAIN_OBJECT_CERTIFIED: &str = "object_certified";
/// That, said for people.
pub const GAIN_CERTIFICATE: &str = "certificate";

/// Entries of [`RECORDER`].
pub const MASTER_SAMPLES: &str = "master_samples";
pub const SLAVE_SAMPLES: &str = "slave_samples";
pub const STATS_SAMPLES: &str = "stats_samples";
pub const LOST_MASTER: &str = "recorder_lost_master";
pub const LOST_SLAVE: &str = "recorder_lost_slave";
pub const DEADLINE_MISSES: &str = "deadline_misses";
pub const SLAVE_GAPS: &str = "slave_gaps";
pub const FAILED_CONNECTIONS: &str = "failed_connections";
pub const CPU_PERCENT: &str = "cpu_percent";

/// Entries of [`RUN`] of a model's run (a config naming a model file): the
/// model's name and [`tandem::pwa::PwaModel::fingerprint`], in place of
/// the family's plant fingerprint. A reader of the family's recordings
/// only refuses a file that has them.
pub const RUN_MODEL: &str = "model";
pub const RUN_MODEL_FINGERPRINT: &str = "model_fingerprint";
/// Entry of [`RUN`]: the version of the stepper that made the run
/// (`tandem::pwa_stepper::STEPPER_VERSION`), so a replay knows whether to
/// reproduce it bit for bit (the family's runs have it since they step the
/// paper's model).
pub const RUN_STEPPER_VERSION: &str = "stepper_version";
/// Entry of [`GAINS`] of a model's gain: the model it was made for.
pub const GAIN_MODEL_FINGERPRINT: &str = "model_fingerprint";
