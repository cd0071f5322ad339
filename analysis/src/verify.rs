//! `tandem-recorder verify`: a recording rebuilt from the file alone (its
//! config and gains attachments, its rate), replayed bit for bit, and its
//! own timing held against what its gain is certified for.

use crate::completeness::{Completeness, Extent};
use crate::pairing::Pairing;
use crate::replay::{EARLIER_STEPPER_TOLERANCE, Exactness, Replay, ReplayOutcome};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use std::path::Path;
use tandem::model_config::{ModelConfig, names_a_model};
use tandem::pwa_gains::ModelGains;
use tandem::run_config::RunConfig;
use tandem::{Config, Coverage, FingerprintCheck, Gains};
use tandem_format::read::{FileInfo, Recording, Sample, Stored, Visit};
use tandem_format::run_record::RunRecord;
use tandem_format::ticks::ChannelFields;

/// A recorded run as rebuilt from its file alone: what a replay needs,
/// each named where it is missing.
pub struct RebuiltRun {
    /// The run as the loop ran it (every run a model).
    pub run: RunConfig,
    pub object: RecordedObject,
    /// How its vector channels name their fields.
    pub fields: ChannelFields,
    /// How closely a replay must reproduce it.
    pub exactness: Exactness,
}

/// The recorded config's object with the gains it was run with, of one
/// kind: a `[plant]` config comes with the paper's gains file, a model's
/// config with a model's gains file.
pub enum RecordedObject {
    PlantFile {
        config: Box<Config>,
        gains: Box<Gains>,
    },
    /// The texts of the gains file and of the model file as attached (what
    /// `tandem-synth certify` is given again).
    Model {
        config: Box<ModelConfig>,
        gains: Box<ModelGains>,
        gains_text: String,
        model_text: String,
    },
}

/// What a gain's certificate says of the recorded object.
struct ObjectCoverage {
    describe: String,
    certified: bool,
    /// Why the object lies outside it, where it does.
    outside: Option<String>,
}

impl RebuiltRun {
    /// K, m x n of the run's model.
    pub fn k(&self) -> DMatrix<f64> {
        match &self.object {
            RecordedObject::PlantFile { gains, .. } => {
                DMatrix::from_row_slice(1, 4, gains.k.as_slice())
            }
            RecordedObject::Model { gains, .. } => gains.k.clone(),
        }
    }

    pub fn rate_hz(&self) -> f64 {
        self.run.timing().rate_hz
    }

    fn coverage(&self) -> ObjectCoverage {
        match &self.object {
            RecordedObject::PlantFile { config, gains } => {
                let coverage = gains.coverage(&config.plant);
                ObjectCoverage {
                    describe: coverage.describe(gains),
                    certified: coverage.is_certified(),
                    outside: match coverage {
                        Coverage::Outside(why) => Some(why),
                        _ => None,
                    },
                }
            }
            RecordedObject::Model { gains, .. } => ObjectCoverage {
                describe: format!(
                    "model {} ({}), made for its fingerprint {}",
                    gains.file.model, gains.file.method, gains.file.model_fingerprint
                ),
                certified: true,
                outside: None,
            },
        }
    }

    /// The files `tandem-synth certify` takes for this scenario, by name.
    fn files(&self) -> Vec<(&'static str, String)> {
        match &self.object {
            RecordedObject::PlantFile { config, gains } => vec![
                ("config.toml", config.to_toml()),
                ("gains.toml", gains.to_toml()),
            ],
            RecordedObject::Model {
                config,
                gains_text,
                model_text,
                ..
            } => vec![
                ("config.toml", config.to_toml("model.toml".as_ref())),
                ("model.toml", model_text.clone()),
                ("gains.toml", gains_text.clone()),
            ],
        }
    }
}

/// A recording's run rebuilt from its file: the `config.toml` attachment at the
/// recorded rate (checked against the recorded scenario id), with the
/// `model.toml` attachment where the config names a model, and the
/// `gains.toml` attachment.
pub fn rebuild(run: &FileInfo) -> Result<RebuiltRun, String> {
    let text = |name: &str| {
        let bytes = run
            .attachments
            .get(name)
            .ok_or_else(|| format!("has no {name} attachment (a replay needs it)"))?;
        String::from_utf8(bytes.clone()).map_err(|_| format!("its {name} attachment is not UTF-8"))
    };
    let config_text = text("config.toml")?;
    let model_text = names_a_model(&config_text)
        .then(|| text("model.toml"))
        .transpose()?;
    let mut config = if let Some(model_text) = &model_text {
        let model = ModelConfig::parse_with_model(
            &config_text,
            "config.toml".as_ref(),
            model_text,
            "model.toml".as_ref(),
        );
        RunConfig::of_model(
            model.map_err(|e| format!("its config.toml and model.toml attachments: {e}"))?,
        )
    } else {
        let attached = |e: tandem::config::ConfigError| format!("its config.toml attachment: {e}");
        let plant_file = Config::parse(&config_text, "config.toml".as_ref()).map_err(attached)?;
        RunConfig::of_plant_file(plant_file).map_err(attached)?
    };
    let record = RunRecord::read(&run.metadata)?;
    config.timing_mut().rate_hz = record.rate_hz;
    if record.scenario_id != config.scenario_id() {
        return Err(format!(
            "its config.toml attachment at {} Hz is scenario {:016x}, the run recorded {:016x}",
            config.timing().rate_hz,
            config.scenario_id(),
            record.scenario_id
        ));
    }
    let gains_text = text("gains.toml")?;
    let gains_error = |e: tandem::gains::GainsError| format!("its gains.toml attachment: {e}");
    let (object, fields) = match config.plant_file() {
        Some(family) => {
            let gains = Gains::parse(
                &gains_text,
                "gains.toml".as_ref(),
                &family.plant,
                FingerprintCheck::Override,
            );
            let object = RecordedObject::PlantFile {
                config: Box::new(family),
                gains: Box::new(gains.map_err(gains_error)?),
            };
            (
                object,
                ChannelFields::family().in_format(record.tick_format),
            )
        }
        None => {
            let model = config.model_config();
            let gains = ModelGains::parse(&gains_text, "gains.toml".as_ref(), &model.model)
                .map_err(gains_error)?;
            let object = RecordedObject::Model {
                config: Box::new(model.clone()),
                gains: Box::new(gains),
                gains_text,
                model_text: model_text.clone().unwrap_or_default(),
            };
            let fields = ChannelFields::of_model(&model.model)?;
            (object, fields.in_format(record.tick_format))
        }
    };
    Ok(RebuiltRun {
        exactness: Exactness::of_recorded_stepper(record.stepper_version.as_deref()),
        run: config,
        object,
        fields,
    })
}

/// Replays a file as it is read: the scenario from what precedes the first
/// message, then every sample through the [`Pairing`].
pub struct Verifier {
    pairing: Result<Pairing, String>,
    scenario: Option<RebuiltRun>,
    extent: Extent,
}

impl Verifier {
    /// For the file `info` describes ([`tandem_format::read::header`]): its
    /// scenario, or why it has none.
    pub fn new(info: &FileInfo) -> Self {
        match rebuild(info) {
            Ok(scenario) => Self {
                pairing: Ok(Pairing::new(
                    Replay::held_to(
                        &scenario.run,
                        &scenario.k(),
                        &scenario.fields,
                        scenario.exactness,
                    ),
                    scenario.rate_hz(),
                )),
                scenario: Some(scenario),
                extent: Extent::default(),
            },
            Err(why) => Self {
                pairing: Err(why),
                scenario: None,
                extent: Extent::default(),
            },
        }
    }
}

impl Visit for Verifier {
    fn sample(&mut self, sample: &Sample, stored: &Stored<'_>) {
        self.take(sample, stored.log_time);
    }
}

impl Verifier {
    fn take(&mut self, sample: &Sample, log_time: u64) {
        self.extent.take(sample);
        let Ok(pairing) = &mut self.pairing else {
            return;
        };
        pairing.take(sample, log_time);
    }
}

/// Why a file gets no verdict.
#[derive(Debug, Clone, PartialEq)]
pub enum VerifyError {
    /// The file lacks what a replay needs (exit 2).
    Unreplayable(String),
    /// The certificate's figures could not be had.
    Budget(String),
}

impl std::fmt::Display for VerifyError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Unreplayable(why) | Self::Budget(why) => f.write_str(why),
        }
    }
}

impl Verifier {
    /// The replay alone (no certificate's figures), once the whole file is
    /// read: what it found, and the longest run of safe ticks.
    pub fn replay(self) -> Result<(ReplayOutcome, u64), VerifyError> {
        Ok(self.pairing.map_err(VerifyError::Unreplayable)?.finish())
    }

    /// The verdict, once the whole file is read. `budget`: what the gain
    /// is certified for ([`certified_budget`]).
    pub fn finish(
        self,
        info: &FileInfo,
        budget: impl FnOnce(&RebuiltRun) -> Result<Budget, String>,
    ) -> Result<Verdict, VerifyError> {
        let pairing = self.pairing.map_err(VerifyError::Unreplayable)?;
        let scenario = self.scenario.expect("a pairing has its scenario");
        let (replay, longest_safe) = pairing.finish();
        let budget = budget(&scenario).map_err(VerifyError::Budget)?;
        let timing = envelope(&scenario, budget, replay.longest_held_run, longest_safe);
        let replay_identical = replay.identical_where_replayable() && replay.compared > 0;
        let completeness = Completeness::of(info, &self.extent);
        let verdict = Word::of(&replay, timing.finding, completeness.complete);
        Ok(Verdict {
            path: info.path.display().to_string(),
            verdict,
            exit: verdict.exit().code(),
            passed: verdict == Word::Ok,
            replay_identical,
            replay,
            timing,
            completeness,
        })
    }
}

/// The run's timing against its gain's certificate for the recorded object.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Envelope {
    /// The sampled rate with every answer on time (1/s), None: no certificate.
    pub on_time_rate: Option<f64>,
    /// sqrt(cond P) of that certificate.
    pub on_time_overshoot: Option<f64>,
    /// Half of it: the rate held ticks may cost.
    pub rate: Option<f64>,
    /// N_max(rate): the most consecutive held ticks that still certify it.
    pub max_held: Option<u64>,
    pub longest_held_run: u64,
    pub longest_safe_run: u64,
    pub inside: bool,
    pub finding: Timing,
    /// Whether the gain's certificate covers the recorded object.
    pub object: String,
    pub object_certified: bool,
    pub why: Option<String>,
}

/// What the gain is certified for at the recorded object and rate: N_max
/// at half the on-time sampled rate (as the soak's G4).
pub use tandem_cli::certificate::HeldBudget as Budget;

/// The budget from `tandem-synth certify` (beside this binary): the
/// recorder does not link the solver, whose BLAS starts threads of its own
/// in every process that loads it, and the recorder's threads are all
/// SCHED_IDLE so that it never takes a CPU from the loop.
pub fn certified_budget(scenario: &RebuiltRun) -> Result<Budget, String> {
    with_gain_args(scenario, |gain_args| {
        tandem_cli::certificate::held_budget(
            &tandem_cli::certificate::synth_beside_current_exe(),
            gain_args,
            None,
        )
    })
}

/// `f` given `tandem-synth certify`'s arguments for the recorded gain and
/// object: its config and gains attachments, written for the call.
pub fn with_gain_args<T>(
    scenario: &RebuiltRun,
    f: impl FnOnce(&[std::ffi::OsString]) -> Result<T, String>,
) -> Result<T, String> {
    let dir = std::env::temp_dir().join(format!(
        "tandem-verify-{}-{:x}",
        std::process::id(),
        scenario.run.scenario_id()
    ));
    std::fs::create_dir_all(&dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let config = dir.join("config.toml");
    let gains = dir.join("gains.toml");
    let written = (scenario.files().into_iter())
        .try_for_each(|(name, text)| std::fs::write(dir.join(name), text));
    let gain_args: Vec<std::ffi::OsString> = vec![
        "--allow-plant-mismatch".into(),
        "--gains".into(),
        gains.into(),
        "--config".into(),
        config.into(),
    ];
    let result = written
        .map_err(|e| format!("cannot write in {}: {e}", dir.display()))
        .and_then(|()| f(&gain_args));
    let _ = std::fs::remove_dir_all(&dir);
    result
}

/// N_max for the gain at half its on-time rate at the recorded object (as
/// the soak's G4), against the longest held and safe runs. A safe tick
/// counts as a held one: the certificate's model of an actuator keeping
/// its command (exact for `--safe-input hold`).
pub fn envelope(
    scenario: &RebuiltRun,
    budget: Budget,
    longest_held_run: u64,
    longest_safe_run: u64,
) -> Envelope {
    let coverage = scenario.coverage();
    let longest = longest_held_run.max(longest_safe_run);
    let (finding, why) = match (budget.max_held, &coverage) {
        (None, _) => (
            Timing::Uncertified,
            Some("the gain has no sampled certificate for this object".to_string()),
        ),
        (
            _,
            ObjectCoverage {
                outside: Some(why), ..
            },
        ) => (
            Timing::Uncertified,
            Some(format!(
                "the object lies outside the gain's certificate: {why}"
            )),
        ),
        (Some(n), _) if longest > n => (
            Timing::Outside,
            Some(format!(
                "the longest run of late ticks, {longest}, exceeds N_max {n}"
            )),
        ),
        _ => (Timing::Inside, None),
    };
    Envelope {
        on_time_rate: budget.on_time_rate,
        on_time_overshoot: budget.on_time_overshoot,
        rate: budget.rate,
        max_held: budget.max_held,
        longest_held_run,
        longest_safe_run,
        inside: why.is_none(),
        finding,
        object: coverage.describe,
        object_certified: coverage.certified,
        why,
    }
}

/// The timing finding: the run's late ticks against its gain's certificate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Timing {
    /// Every run of late ticks within N_max.
    Inside,
    /// A run of late ticks longer than N_max.
    Outside,
    /// No certificate for this object: nothing to hold the timing against.
    Uncertified,
}

/// The one word `verify` says of a file, from the best to the worst: the
/// worst finding decides, and the exit status is the worst over the files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Word {
    /// Replayed bit for bit, timing inside the certificate, the file whole.
    Ok,
    /// Replayed bit for bit, but the gain has no certificate for the object.
    Uncertified,
    /// A run of late ticks longer than the certificate allows.
    OutsideCertificate,
    /// The file is cut short, or holds no tick to replay: what it holds may
    /// pass, the run is not all there.
    Incomplete,
    /// A replayed tick differs from the recorded one.
    Diverged,
    /// The file cannot be read or lacks what a replay needs.
    Unreadable,
}

impl Word {
    pub const ALL: [Word; 6] = [
        Word::Ok,
        Word::Uncertified,
        Word::OutsideCertificate,
        Word::Incomplete,
        Word::Diverged,
        Word::Unreadable,
    ];

    /// The verdict of a file that was read: the worst of its findings. A
    /// file with no tick to replay has no evidence of its run: incomplete.
    pub fn of(replay: &ReplayOutcome, timing: Timing, complete: bool) -> Self {
        if !replay.identical_where_replayable() {
            Word::Diverged
        } else if !complete || replay.compared == 0 {
            Word::Incomplete
        } else {
            match timing {
                Timing::Outside => Word::OutsideCertificate,
                Timing::Uncertified => Word::Uncertified,
                Timing::Inside => Word::Ok,
            }
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Word::Ok => "ok",
            Word::Uncertified => "uncertified",
            Word::OutsideCertificate => "outside-certificate",
            Word::Incomplete => "incomplete",
            Word::Diverged => "diverged",
            Word::Unreadable => "unreadable",
        }
    }

    pub fn exit(self) -> tandem_cli::Exit {
        use tandem_cli::Exit;
        match self {
            Word::Ok => Exit::Ok,
            Word::Uncertified => Exit::NoCertificate,
            Word::OutsideCertificate => Exit::Budget,
            Word::Incomplete => Exit::Incomplete,
            Word::Diverged => Exit::Diverged,
            Word::Unreadable => Exit::Usage,
        }
    }
}

impl std::fmt::Display for Word {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// What `verify` says of one file it could read.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Verdict {
    pub path: String,
    /// The worst finding, in one word.
    pub verdict: Word,
    /// The exit code that word carries.
    pub exit: u8,
    pub replay: ReplayOutcome,
    pub replay_identical: bool,
    pub timing: Envelope,
    pub completeness: Completeness,
    /// Whether the verdict is ok.
    pub passed: bool,
}

/// What `verify` says of a file it cannot judge.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Unreadable {
    pub path: String,
    pub verdict: Word,
    pub exit: u8,
    pub why: String,
}

/// What `verify --json` prints: the worst verdict over the files, its exit
/// code, and each file's judgement. The chaos test, the soak and the tests
/// read it through this type.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct VerifyOutput {
    pub verdict: Word,
    pub exit: u8,
    pub verdicts: Vec<Judgement>,
}

impl VerifyOutput {
    /// The worst over `judgements` (ok when there are none).
    pub fn of(judgements: Vec<Judgement>) -> Self {
        let verdict = judgements
            .iter()
            .map(Judgement::word)
            .max()
            .unwrap_or(Word::Ok);
        Self {
            verdict,
            exit: verdict.exit().code(),
            verdicts: judgements,
        }
    }
}

/// One file's judgement, read or not.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Judgement {
    Judged(Box<Verdict>),
    Unreadable(Unreadable),
}

impl Judgement {
    pub fn unreadable(path: &Path, why: impl std::fmt::Display) -> Self {
        Judgement::Unreadable(Unreadable {
            path: path.display().to_string(),
            verdict: Word::Unreadable,
            exit: Word::Unreadable.exit().code(),
            why: why.to_string(),
        })
    }

    pub fn word(&self) -> Word {
        match self {
            Judgement::Judged(v) => v.verdict,
            Judgement::Unreadable(_) => Word::Unreadable,
        }
    }

    pub fn path(&self) -> &str {
        match self {
            Judgement::Judged(v) => &v.path,
            Judgement::Unreadable(u) => &u.path,
        }
    }

    pub fn describe(&self) -> String {
        match self {
            Judgement::Judged(v) => v.describe(),
            Judgement::Unreadable(u) => format!("{}\n  verdict: unreadable: {}", u.path, u.why),
        }
    }
}

impl Verdict {
    /// The verdict on a recording in memory (its samples in the order the
    /// recorder writes them).
    pub fn of(
        run: &Recording,
        budget: impl FnOnce(&RebuiltRun) -> Result<Budget, String>,
    ) -> Result<Self, VerifyError> {
        let info = run.info();
        let mut verifier = Verifier::new(&info);
        for sample in run.samples() {
            verifier.take(&sample, 0);
        }
        verifier.finish(&info, budget)
    }

    /// The lines for people: one per finding, then the verdict.
    pub fn describe(&self) -> String {
        let mut out = format!("{}\n  replay: {}", self.path, self.replay_line());
        let r = &self.replay;
        for i in &r.not_replayable {
            out.push_str(&format!(
                "\n    not replayable: ticks {}..={} ({})",
                i.from, i.to, i.reason
            ));
        }
        if r.streams > 1 {
            out.push_str(&format!(
                "\n    {} master streams: each replayed from its first recorded state",
                r.streams
            ));
        }
        out.push_str(&format!("\n  timing: {}", self.timing_line()));
        out.push_str(&format!("\n  object: {}", self.timing.object));
        out.push_str(&format!(
            "\n  completeness: {}",
            self.completeness.describe()
        ));
        out.push_str(&format!("\n  verdict: {}", self.verdict));
        out
    }

    fn replay_line(&self) -> String {
        let r = &self.replay;
        let mut counts = format!(
            "{} of {} ticks identical bit for bit",
            r.identical, r.compared
        );
        if r.close > 0 {
            counts += &format!(
                ", {} within {EARLIER_STEPPER_TOLERANCE:e} (recorded by an earlier stepper)",
                r.close
            );
        }
        match &r.first_divergence {
            Some(d) => format!(
                "diverged, {counts}; first divergence: tick {}, {} {}: recorded {:?}, replayed {:?}",
                d.tick, d.topic, d.field, d.recorded, d.replayed
            ),
            None if self.replay_identical => format!("identical, {counts}"),
            None => format!("nothing replayed: no tick of the file can be replayed ({counts})"),
        }
    }

    fn timing_line(&self) -> String {
        let t = &self.timing;
        let figures = format!(
            "longest held run {}, longest safe run {}, N_max {} at {} 1/s",
            t.longest_held_run,
            t.longest_safe_run,
            t.max_held.map_or("none".into(), |n| n.to_string()),
            t.rate.map_or("–".into(), |r| format!("{r:.4}")),
        );
        let why = t.why.as_deref().unwrap_or("");
        match t.finding {
            Timing::Inside => format!("inside the certificate ({figures})"),
            Timing::Outside => format!("outside the certificate: {why} ({figures})"),
            Timing::Uncertified => format!("no certificate for this object: {why} ({figures})"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::replay::Answer;
    use crate::replay::tests::recorded;
    use std::collections::BTreeMap;
    use tandem::loop_sim::LoopSimulation;
    use tandem_format::run_record::RunObject;

    fn config() -> Config {
        let mut config = Config::default();
        config.timing.duration_s = 0.5;
        config
    }

    /// The reference run as a recording: its samples, attachments and metadata.
    fn recording() -> Recording {
        let config = config();
        let gains = Gains::preset("paper").unwrap();
        let mut run = Recording::default();
        let k = DMatrix::from_row_slice(1, 4, gains.k.as_slice());
        for tick in LoopSimulation::new(&RunConfig::of_plant_file(config).unwrap(), &k) {
            let (master, answer) = recorded(&tick, false);
            run.master.push(master);
            push_answer(&mut run, answer);
        }
        run.attachments
            .insert("config.toml".into(), config.to_toml().into_bytes());
        run.attachments
            .insert("gains.toml".into(), gains.to_toml().into_bytes());
        let record = RunRecord {
            version: "test".into(),
            run_id: "verify-unit".into(),
            scenario_id: config.scenario_id(),
            rate_hz: config.timing.rate_hz,
            object: RunObject::PlantFile {
                plant_fingerprint: config.plant.fingerprint(),
                config_toml: config.to_toml(),
            },
            stepper_version: Some(tandem::pwa_stepper::STEPPER_VERSION.to_string()),
            master_sample_type: tandem_runtime::wire::MASTER_SAMPLE_TYPE.into(),
            slave_sample_type: tandem_runtime::wire::SLAVE_SAMPLE_TYPE.into(),
            tick_format: tandem_format::tick_format::TickFormat::V1Json,
        };
        (run.metadata).insert(tandem_format::metadata::RUN.into(), record.entries());
        run.metadata
            .insert(tandem_format::metadata::RECORDER.into(), BTreeMap::new());
        run
    }

    fn push_answer(run: &mut Recording, answer: Answer) {
        run.slave.push(answer.state);
        run.error.push(answer.error);
        run.control.push(answer.control);
        run.timing.push(answer.timing);
    }

    /// The paper's K at 1 kHz, as `tandem-synth certify` gives it
    /// (tests/verify.rs runs the binary).
    fn paper_budget(max_held: u64) -> impl FnOnce(&RebuiltRun) -> Result<Budget, String> {
        move |_| {
            Ok(Budget {
                on_time_rate: Some(0.7858),
                on_time_overshoot: Some(9.0),
                rate: Some(0.7858 / 2.0),
                max_held: Some(max_held),
            })
        }
    }

    #[test]
    fn a_recording_rebuilds_its_scenario_and_replays_identical() {
        let run = recording();
        assert!(rebuild(&run.info()).is_ok());
        let verdict = Verdict::of(&run, paper_budget(195)).unwrap();
        assert!(verdict.passed, "{}", verdict.describe());
        assert_eq!(verdict.verdict, Word::Ok);
        assert_eq!(verdict.replay.compared, 501);
        assert_eq!(verdict.replay.streams, 1);
        assert_eq!(verdict.timing.rate, Some(0.7858 / 2.0));
        assert!(
            verdict
                .describe()
                .contains("timing: inside the certificate")
        );
        assert!(verdict.describe().ends_with("verdict: ok"));
        let uncertified = Verdict::of(&run, |_| {
            Ok(Budget {
                on_time_rate: None,
                on_time_overshoot: None,
                rate: None,
                max_held: None,
            })
        })
        .unwrap();
        assert!(!uncertified.passed && uncertified.replay_identical);
        assert_eq!(uncertified.verdict, Word::Uncertified);
        assert!(uncertified.describe().contains("no sampled certificate"));
        let mut cut = recording();
        cut.metadata.remove(tandem_format::metadata::RECORDER);
        let verdict = Verdict::of(&cut, paper_budget(195)).unwrap();
        assert_eq!(verdict.verdict, Word::Incomplete);
        assert_eq!(verdict.completeness.last_tick, Some(500));
        assert!(verdict.replay_identical, "what is there replays");
    }

    #[test]
    fn the_worst_finding_is_the_verdict_and_each_verdict_has_its_own_exit() {
        let identical = ReplayOutcome {
            compared: 10,
            identical: 10,
            ..ReplayOutcome::default()
        };
        let diverged = ReplayOutcome {
            identical: 9,
            ..identical.clone()
        };
        let nothing = ReplayOutcome::default();
        assert_eq!(Word::of(&identical, Timing::Inside, true), Word::Ok);
        assert_eq!(
            Word::of(&identical, Timing::Uncertified, true),
            Word::Uncertified
        );
        assert_eq!(
            Word::of(&identical, Timing::Outside, true),
            Word::OutsideCertificate
        );
        assert_eq!(
            Word::of(&identical, Timing::Outside, false),
            Word::Incomplete
        );
        assert_eq!(Word::of(&nothing, Timing::Inside, true), Word::Incomplete);
        assert_eq!(Word::of(&diverged, Timing::Inside, false), Word::Diverged);
        let codes: std::collections::BTreeSet<u8> =
            Word::ALL.iter().map(|w| w.exit().code()).collect();
        assert_eq!(codes.len(), Word::ALL.len(), "one code a verdict");
        assert!(Word::ALL.windows(2).all(|w| w[0] < w[1]), "best to worst");
    }

    #[test]
    fn verify_output_is_the_worst_verdict_and_reads_back_as_written() {
        let unreadable = Judgement::unreadable(Path::new("a.mcap"), "not an MCAP file");
        let output = VerifyOutput::of(vec![unreadable]);
        assert_eq!(output.verdict, Word::Unreadable);
        assert_eq!(output.exit, Word::Unreadable.exit().code());
        let text = serde_json::to_string(&output).unwrap();
        let back: VerifyOutput = serde_json::from_str(&text).unwrap();
        assert_eq!(serde_json::to_string(&back).unwrap(), text);
        assert!(
            matches!(&back.verdicts[0], Judgement::Unreadable(u) if u.why == "not an MCAP file")
        );
        let none = VerifyOutput::of(Vec::new());
        assert_eq!((none.verdict, none.exit), (Word::Ok, 0));
    }

    #[test]
    fn what_a_replay_needs_is_named_when_missing_or_inconsistent() {
        for missing in ["config.toml", "gains.toml"] {
            let mut run = recording();
            run.attachments.remove(missing);
            let error = rebuild(&run.info()).err().unwrap();
            assert_eq!(
                error,
                format!("has no {missing} attachment (a replay needs it)")
            );
        }
        let mut run = recording();
        run.metadata
            .get_mut(tandem_format::metadata::RUN)
            .unwrap()
            .insert(tandem_format::metadata::RUN_RATE_HZ.into(), "500".into());
        let error = rebuild(&run.info()).err().unwrap();
        assert!(error.contains("at 500 Hz is scenario"), "{error}");
        let mut run = recording();
        run.metadata.clear();
        assert_eq!(
            rebuild(&run.info()).err().unwrap(),
            "has no `tandem` metadata record"
        );
    }

    #[test]
    fn a_dead_masters_safe_ticks_and_a_second_stream_are_named_and_replayed_around() {
        let mut run = recording();
        // The master dies after tick 200: its samples and the answers stop,
        // the slave sends safe ticks for 201..=260, then a new master runs.
        run.master.truncate(201);
        run.slave.truncate(201);
        run.error.truncate(201);
        run.control.truncate(201);
        run.timing.truncate(201);
        let config = config();
        let k = DMatrix::from_row_slice(1, 4, &tandem::gains::K_PAPER);
        let first = LoopSimulation::new(&RunConfig::of_plant_file(config).unwrap(), &k).next();
        let (_, template) = recorded(&first.unwrap(), false);
        for tick in 201..=260u64 {
            let mut safe = template;
            safe.state.t = tick as f64 / 1000.0;
            safe.state.master_seq = 200;
            safe.timing.safe_mode = true;
            push_answer(&mut run, safe);
        }
        let restarted = recording();
        run.master.extend(restarted.master.iter().take(100));
        for i in 0..100 {
            push_answer(
                &mut run,
                Answer {
                    state: restarted.slave[i],
                    error: restarted.error[i],
                    control: restarted.control[i],
                    timing: restarted.timing[i],
                    log_time: 0,
                },
            );
        }
        let verdict = Verdict::of(&run, paper_budget(195)).unwrap();
        assert!(verdict.replay_identical, "{}", verdict.describe());
        assert_eq!(verdict.replay.streams, 2);
        assert_eq!(verdict.replay.compared, 301);
        assert_eq!(
            verdict.replay.not_replayable,
            [crate::replay::Interval {
                from: 201,
                to: 260,
                reason: "slave in safe mode".into()
            }]
        );
        assert_eq!(verdict.timing.longest_safe_run, 60);
        assert!(verdict.timing.inside, "60 safe ticks are within N_max 195");
        let tighter = Verdict::of(&run, paper_budget(59)).unwrap();
        assert!(!tighter.passed && tighter.replay_identical);
        assert_eq!(tighter.verdict, Word::OutsideCertificate);
        assert_eq!(
            tighter.timing.why.as_deref(),
            Some("the longest run of late ticks, 60, exceeds N_max 59")
        );
    }
}
