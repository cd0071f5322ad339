//! `tandem-recorder replay`'s writing: a recording rewritten with the
//! slave's answers under another gain ([`tandem_analysis::what_if`]),
//! every other message (the master's ticks, statistics, events) copied as
//! it was, at its recorded time, so Foxglove shows the two side by side.

use crate::run_records::gain_record;
use crate::sink::{Compression, McapSink, SinkError};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use tandem::pwa::{MAX_INPUTS, MAX_STATES};
use tandem_analysis::pairing::Pairing;
use tandem_analysis::replay::Answer;
use tandem_analysis::verify::{RebuiltRun, rebuild};
use tandem_analysis::what_if::{ReplaySummary, SafeInput, WhatIf, WhatIfCounts};
use tandem_cli::{Failure, GainArgs};
use tandem_format::metadata;
use tandem_format::read::{self, FileInfo, Sample, Stored, Visit};
use tandem_format::run_record::{GainRecord, RunRecord};
use tandem_format::schema::{LOOP_TIMING, SLAVE_CONTROL, SLAVE_STATE, SYNC_ERROR};
use tandem_format::tick_channels::TickChannels;
use tandem_format::tick_proto::SLAVE_TICK;
use tandem_format::ticks::ChannelFields;
use tandem_runtime::wire::{Flags, ModelTag, SlaveSample};

/// `source` replayed with the gain `gain` names, written to `output`.
pub fn replay_under(
    source: &Path,
    gain: &GainArgs,
    output: &Path,
    safe_input: SafeInput,
) -> Result<ReplaySummary, Failure> {
    let unreadable = |why: String| Failure::usage(format!("{}: {why}", source.display()));
    let header = read::header(source).map_err(|e| Failure::usage(e.to_string()))?;
    let rebuilt = rebuild(&header).map_err(unreadable)?;
    let fields = ChannelFields::of_file(&header).map_err(unreadable)?;
    let loop_gain = gain.require_for(&rebuilt.run)?;
    let (gain_entries, gains_text) = gain_record(&rebuilt.run, gain)?
        .ok_or_else(|| Failure::usage("give --gains FILE or preset:NAME"))?;
    let ticks = TickChannels::of(fields.format(), rebuilt.run.model()).map_err(Failure::usage)?;
    let mut sink = McapSink::create_of(output, Compression::RECORDER, ticks)?;
    let source_gain = GainRecord::read(&header.metadata)
        .ok()
        .flatten()
        .map(|g| g.origin);
    let safe = format!("{safe_input:?}").to_lowercase();
    let replay_entries = [
        (metadata::REPLAY_SOURCE, source.display().to_string()),
        (
            metadata::REPLAY_SOURCE_GAIN,
            source_gain.clone().unwrap_or_default(),
        ),
        (metadata::REPLAY_GAIN, loop_gain.origin.clone()),
        (metadata::REPLAY_SAFE_INPUT, safe),
    ];
    let replay_entries: BTreeMap<String, String> = (replay_entries.into_iter())
        .map(|(name, value)| (name.to_string(), value))
        .collect();
    write_records(&mut sink, &header, &rebuilt, &gain_entries, &gains_text)?;
    sink.metadata(metadata::REPLAY, replay_entries)?;
    let what_if = WhatIf::new(&rebuilt.run, &loop_gain.k, safe_input);
    let mut rewriter = Rewriter {
        pairing: Some(Pairing::new(what_if, rebuilt.rate_hz())),
        sink,
        model: ModelTag::of(rebuilt.run.model()),
        failed: None,
    };
    let info = read::read(source, &fields, &mut rewriter).map_err(|e| unreadable(e.to_string()))?;
    let (counts, mut sink) = rewriter.end()?;
    let source_complete = info.damage.is_none() && info.metadata.contains_key(metadata::RECORDER);
    if let (true, Some(end)) = (source_complete, info.metadata.get(metadata::RECORDER)) {
        sink.metadata(metadata::RECORDER, end.clone())?;
    }
    sink.finish()?;
    Ok(ReplaySummary {
        source: source.to_path_buf(),
        output: output.to_path_buf(),
        gain: loop_gain.origin,
        certificate: loop_gain.certificate,
        source_gain,
        source_complete,
        counts,
    })
}

/// Refuses outputs that would overwrite what is read, or each other: the
/// source or one of its parts (the writer replaces its file as it opens
/// it, before the source is read), or one output named twice.
pub fn check_outputs(source: &Path, outputs: &[PathBuf]) -> Result<(), Failure> {
    use std::os::unix::fs::MetadataExt;
    let identity = |path: &Path| std::fs::metadata(path).ok().map(|m| (m.dev(), m.ino()));
    let read: Vec<(u64, u64)> = (1..)
        .map(|index| crate::sink::part_path(source, index))
        .map_while(|part| identity(&part))
        .collect();
    let mut written: Vec<(PathBuf, Option<(u64, u64)>)> = Vec::new();
    for output in outputs {
        let id = identity(output);
        if id.is_some_and(|id| read.contains(&id)) {
            return Err(Failure::usage(format!(
                "--output {} is the recording being replayed or one of its parts: \
                 give another file",
                output.display()
            )));
        }
        let same = |(path, other): &(PathBuf, Option<(u64, u64)>)| {
            path == output || (id.is_some() && *other == id)
        };
        if written.iter().any(same) {
            return Err(Failure::usage(format!(
                "--output {} is given twice: one file for each --gains",
                output.display()
            )));
        }
        written.push((output.clone(), id));
    }
    Ok(())
}

/// The source's records with its run id and gain replaced. Its stepper is
/// kept: the master's ticks are the source's, so a replay of an earlier
/// stepper's recording is held to what that recording is held to.
fn write_records(
    sink: &mut McapSink,
    header: &FileInfo,
    rebuilt: &RebuiltRun,
    gain: &GainRecord,
    gains_text: &[u8],
) -> Result<(), Failure> {
    let mut run = RunRecord::read(&header.metadata).map_err(Failure::usage)?;
    run.run_id = format!("{} under {}", run.run_id, gain.origin);
    run.version = env!("CARGO_PKG_VERSION").to_string();
    debug_assert_eq!(run.scenario_id, rebuilt.run.scenario_id());
    sink.metadata(metadata::RUN, run.entries())?;
    sink.metadata(metadata::GAINS, gain.entries())?;
    for (name, data) in &header.attachments {
        if name != "gains.toml" {
            sink.attach(name, "application/toml", data)?;
        }
    }
    sink.attach("gains.toml", "application/toml", gains_text)?;
    Ok(())
}

/// Reads the source: its slave messages are replaced by the replay's
/// answers, every other message is copied.
struct Rewriter {
    pairing: Option<Pairing<WhatIf>>,
    sink: McapSink,
    model: ModelTag,
    failed: Option<SinkError>,
}

fn is_slave_tick(topic: &str) -> bool {
    [
        SLAVE_TICK,
        SLAVE_STATE,
        SYNC_ERROR,
        SLAVE_CONTROL,
        LOOP_TIMING,
    ]
    .contains(&topic)
}

impl Visit for Rewriter {
    fn sample(&mut self, sample: &Sample, stored: &Stored<'_>) {
        if let Some(pairing) = &mut self.pairing {
            pairing.take(sample, stored.log_time);
        }
    }

    fn message(&mut self, stored: &Stored<'_>) {
        if self.failed.is_some() || is_slave_tick(stored.topic) {
            return self.write_answers();
        }
        let copied = (self.sink).copy(
            stored.topic,
            stored.data,
            stored.log_time,
            stored.publish_time,
        );
        if let Err(e) = copied {
            self.failed = Some(e);
        }
        self.write_answers();
    }
}

impl Rewriter {
    fn write_answers(&mut self) {
        let Some(pairing) = &mut self.pairing else {
            return;
        };
        let answers: Vec<Answer> = pairing.consumer().drain().collect();
        answers.iter().for_each(|answer| self.write(answer));
    }

    fn write(&mut self, answer: &Answer) {
        if self.failed.is_none() {
            let sample = slave_sample(answer, self.model);
            self.failed = self.sink.slave_logged_at(&sample, answer.log_time).err();
        }
    }

    /// The file has been read: the ticks still waiting are decided and written.
    fn end(mut self) -> Result<(WhatIfCounts, McapSink), Failure> {
        let pairing = self.pairing.take().expect("taken once");
        let (mut what_if, _, _) = pairing.end();
        let answers: Vec<Answer> = what_if.drain().collect();
        answers.iter().for_each(|answer| self.write(answer));
        match self.failed {
            Some(e) => Err(e.into()),
            None => Ok((what_if.counts().clone(), self.sink)),
        }
    }
}

/// `answer` as the slave's sample that writes it back as recorded: its
/// latencies as the whole nanoseconds they were measured in.
fn slave_sample(answer: &Answer, model: ModelTag) -> SlaveSample {
    let ns = |us: f64| (us * 1e3).round() as u64;
    let mut state = [0.0; MAX_STATES];
    let mut error = [0.0; MAX_STATES];
    let mut input = [0.0; MAX_INPUTS];
    state.copy_from_slice(answer.state.y.as_slice());
    error.copy_from_slice(answer.error.e.as_slice());
    input.copy_from_slice(answer.control.v.as_slice());
    SlaveSample {
        seq: answer.state.seq,
        master_seq: answer.state.master_seq,
        t: answer.state.t,
        master_publish_ns: 0,
        receive_ns: ns(answer.timing.receive_latency_us),
        publish_ns: ns(answer.timing.latency_us),
        model,
        state,
        input,
        error,
        mode: answer.state.mode,
        flags: Flags::from_bits_truncate(answer.state.flags),
    }
}

/// What a replay wrote and what it assumed, for people.
pub fn describe(written: &ReplaySummary) -> String {
    let c = &written.counts;
    let mut out = format!(
        "{}: replayed under {} ({}), from the run under {}: {} ticks answered",
        written.output.display(),
        written.gain,
        written.certificate,
        written
            .source_gain
            .as_deref()
            .unwrap_or("an unrecorded gain"),
        c.answered
    );
    if c.assumed() > 0 {
        out.push_str(&format!(
            "; {} ticks assume the timing does not depend on the gain ({} held, longest run {}; \
             {} in safe mode; {} without a recorded answer)",
            c.assumed(),
            c.held,
            c.longest_held_run,
            c.safe,
            c.unanswered
        ));
    }
    if c.slave_restarts > 0 {
        out.push_str(&format!("; the slave restarted {} times", c.slave_restarts));
    }
    if !written.source_complete {
        out.push_str("; the source is cut short, and so is the replay");
    }
    out
}
