//! `tandem-recorder record`: drains the run's subscribers every few
//! milliseconds into the MCAP sink. It is a subscriber like any other, with
//! buffers for well over 100 ms, so it can never slow the loop; what it
//! misses it counts and logs.

use crate::answers::{AnswerNews, AnswerWatch};
use crate::progress::{Progress, Status};
use crate::schema::{LOG_ERROR, LOG_INFO, LOG_WARNING};
use crate::sink::{McapSink, SinkError, unix_ns};
use std::collections::BTreeMap;
use std::time::Duration;
use tandem::exit::Failure;
use tandem_runtime::clock::monotonic_ns;
use tandem_runtime::shutdown::StopFlag;
use tandem_runtime::transport::{self, Transport};
use tandem_runtime::wire::{
    FLAG_DEADLINE_MISS, FLAG_FINAL, FLAG_GAP, FLAG_SAFE_MODE, ROLE_MASTER, ROLE_SLAVE, RunId,
};

/// How often the subscribers are drained.
pub const DRAIN_PERIOD: Duration = Duration::from_millis(10);
/// How often the current chunk is flushed to the OS (bounds SIGKILL loss).
pub const FLUSH_PERIOD_NS: u64 = 100_000_000;
/// Events about misses and gaps are summarized at most this often.
const EVENT_PERIOD_NS: u64 = 1_000_000_000;

impl From<SinkError> for Failure {
    fn from(e: SinkError) -> Self {
        Failure::runtime(e)
    }
}

/// What to record and how to stop.
pub struct RecordOptions {
    pub run: RunId,
    /// Stop after this long without any sample, once one has arrived.
    pub idle_timeout: Duration,
    /// Stop after this long from the start when no sample has arrived.
    pub start_timeout: Duration,
    /// Metadata records (name -> entries) and attachments (name, media type, bytes).
    pub metadata: Vec<(String, BTreeMap<String, String>)>,
    pub attachments: Vec<(String, String, Vec<u8>)>,
    /// The run's loop rate: 100 ms of unanswered master ticks is news.
    pub rate_hz: f64,
    /// A status line under this label, of this many seconds in total.
    pub progress: Option<(String, Option<f64>)>,
}

/// Counts the recorder keeps about itself.
#[derive(Debug, Default, Clone, Copy)]
pub struct RecordCounts {
    pub master_samples: u64,
    pub slave_samples: u64,
    pub stats_samples: u64,
    /// Samples the recorder itself missed (gaps in the sequence it saw).
    pub master_lost: u64,
    pub slave_lost: u64,
    pub deadline_misses: u64,
    pub slave_gaps: u64,
    /// CPU share of one core the recorder used while recording.
    pub cpu_percent: f64,
    /// No sample arrived within the start timeout.
    pub nothing_arrived: bool,
}

/// Subscriber buffer: the largest the services allow, 100 ms at the highest
/// rate a config accepts (100 kHz), since a lockstep run goes as fast as it
/// can and a buffer costs only shared memory.
pub const BUFFER: usize = transport::MAX_BUFFER;

/// How long to wait for the final statistics after both final samples.
const FINAL_STATS_WAIT_NS: u64 = 500_000_000;

struct Pending {
    misses: u64,
    gaps: u64,
    safe: bool,
    last_event_ns: u64,
}

fn log_answer_news(sink: &mut McapSink, news: &AnswerNews, log_time: u64) -> Result<(), Failure> {
    let (level, text) = match news {
        AnswerNews::Silent { from, to } => (
            LOG_ERROR,
            format!("slave silent: master ticks {from}..{to} unanswered"),
        ),
        AnswerNews::Back { at } => (LOG_INFO, format!("slave answers again at tick {at}")),
    };
    sink.event(level, text, log_time)?;
    Ok(())
}

/// The recorder yields to the loop: under SCHED_IDLE (or at least nice 19)
/// it runs in the loop's idle time, and a waking master or slave preempts
/// it at once. Its buffers hold seconds of samples, so it can afford to wait.
pub const NICE: i32 = 19;

/// Called before any thread starts: threads inherit the policy.
pub fn yield_to_the_loop() {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: plain syscalls on this process with valid arguments.
    let idle = unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) } == 0;
    if !idle && unsafe { libc::setpriority(libc::PRIO_PROCESS, 0, NICE) } != 0 {
        eprintln!(
            "tandem-recorder: warning: cannot lower its priority (SCHED_IDLE or nice {NICE}): {}",
            std::io::Error::last_os_error()
        );
    }
}

/// The event for samples lost before the first one the recorder saw.
fn lost_before(stream: &str, first_seq: u64) -> String {
    format!(
        "recorder lost the first {first_seq} {stream} samples (its stream starts at {first_seq}, not 0)"
    )
}

pub fn record(
    sink: &mut McapSink,
    options: &RecordOptions,
    stop: &StopFlag,
) -> Result<RecordCounts, Failure> {
    yield_to_the_loop();
    let transport = Transport::open(&options.run, "tandem-recorder")?;
    let buffer = BUFFER;
    // Slave and stats first: the master starts once its own subscribers are
    // there, and by then every stream must already reach us.
    let slave = transport::subscriber(&transport.slave_service()?, buffer)?;
    let stats = transport::subscriber(&transport.stats_service()?, 64)?;
    let progress_port = transport::publisher(&transport.recorder_progress()?)?;
    let master = transport::subscriber(&transport.master_service()?, buffer)?;
    for (name, entries) in &options.metadata {
        sink.metadata(name, entries.clone())?;
    }
    for (name, media, data) in &options.attachments {
        sink.attach(name, media, data)?;
    }
    sink.event(
        LOG_INFO,
        format!(
            "recorder started for run {} (buffers of {buffer} samples)",
            options.run
        ),
        unix_ns(),
    )?;
    sink.flush()?;

    let mut counts = RecordCounts::default();
    let started_ns = monotonic_ns();
    let cpu = tandem_runtime::stats::CpuMeter::start();
    let mut next_master: Option<u64> = None;
    let mut next_slave: Option<u64> = None;
    let mut master_final = false;
    let mut slave_final = false;
    let mut last_sample_ns: Option<u64> = None;
    let mut next_flush = monotonic_ns() + FLUSH_PERIOD_NS;
    let mut final_stats = 0u32;
    let mut finals_ns: Option<u64> = None;
    let mut answers = AnswerWatch::new((options.rate_hz / 10.0).ceil() as u64);
    let mut status_line = options
        .progress
        .as_ref()
        .map(|(label, total)| Progress::new(label, *total));
    let mut status = Status::default();
    let mut pending = Pending {
        misses: 0,
        gaps: 0,
        safe: false,
        last_event_ns: 0,
    };

    loop {
        let log_time = unix_ns();
        let mut got = false;
        let drained_before = counts.master_samples + counts.slave_samples;
        while let Some(s) = transport::take(&master)? {
            got = true;
            counts.master_samples += 1;
            if next_master.is_none() {
                sink.event(
                    LOG_INFO,
                    format!("master stream starts at tick {}", s.seq),
                    log_time,
                )?;
                // Ticks before the first one seen are not in the file: lost
                // (a recorder stopped while its buffer overflowed, measured
                // in tests/recording.rs), not to be reported as 0.
                counts.master_lost += s.seq;
                if s.seq > 0 {
                    sink.event(LOG_WARNING, lost_before("master", s.seq), log_time)?;
                }
            }
            if let Some(expected) = next_master
                && s.seq != expected
            {
                if s.seq > expected {
                    counts.master_lost += s.seq - expected;
                    sink.event(
                        LOG_WARNING,
                        format!(
                            "recorder lost {} master samples before tick {}",
                            s.seq - expected,
                            s.seq
                        ),
                        log_time,
                    )?;
                } else {
                    sink.event(
                        LOG_WARNING,
                        format!("new master stream at tick {}", s.seq),
                        log_time,
                    )?;
                }
            }
            next_master = Some(s.seq + 1);
            answers.master(s.seq);
            sink.master(&s)?;
            if s.flags & FLAG_FINAL != 0 {
                master_final = true;
                sink.event(
                    LOG_INFO,
                    format!("master final tick {} (t = {} s)", s.seq, s.t),
                    log_time,
                )?;
            }
        }
        while let Some(s) = transport::take(&slave)? {
            got = true;
            counts.slave_samples += 1;
            if let Some(expected) = next_slave
                && s.seq > expected
            {
                counts.slave_lost += s.seq - expected;
                sink.event(
                    LOG_WARNING,
                    format!(
                        "recorder lost {} slave samples before {}",
                        s.seq - expected,
                        s.seq
                    ),
                    log_time,
                )?;
            }
            if next_slave.is_none() && s.seq > 0 {
                counts.slave_lost += s.seq;
                sink.event(LOG_WARNING, lost_before("slave", s.seq), log_time)?;
            }
            next_slave = Some(s.seq + 1);
            if s.flags & FLAG_DEADLINE_MISS != 0 {
                counts.deadline_misses += 1;
                pending.misses += 1;
            }
            if s.flags & FLAG_GAP != 0 {
                counts.slave_gaps += 1;
                pending.gaps += 1;
            }
            let safe = s.flags & FLAG_SAFE_MODE != 0;
            if !safe && let Some(news) = answers.answer(s.master_seq) {
                log_answer_news(sink, &news, log_time)?;
            }
            if safe != pending.safe {
                pending.safe = safe;
                let (level, text) = if safe {
                    (
                        LOG_ERROR,
                        format!("slave in safe mode at t = {} s: master lost", s.t),
                    )
                } else {
                    (LOG_INFO, format!("slave resynchronized at t = {} s", s.t))
                };
                sink.event(level, text, log_time)?;
            }
            sink.slave(&s)?;
            status.started = true;
            status.t = s.t;
            status.error_norm = s.error.iter().map(|v| v * v).sum::<f64>().sqrt();
            if s.flags & FLAG_FINAL != 0 {
                slave_final = true;
            }
        }
        if let Some(news) = answers.check() {
            log_answer_news(sink, &news, log_time)?;
        }
        while let Some(s) = transport::take(&stats)? {
            counts.stats_samples += 1;
            if s.flags & FLAG_FINAL != 0 {
                final_stats |= s.role;
            }
            sink.stats(&s)?;
        }
        let now = monotonic_ns();
        if let Some(line) = &mut status_line {
            status.deadline_misses = counts.deadline_misses;
            status.lost = counts.master_lost + counts.slave_lost;
            line.update(&status, now);
        }
        // Every drain, samples or not: a master waits for two of these,
        // after its own and the slave's publishers are up, before its first
        // tick (`RecorderGate::await_connected`).
        let written = tandem_runtime::wire::RecorderProgress {
            master_ticks: next_master.unwrap_or(0),
            publish_ns: now,
        };
        transport::publish(&progress_port, written)?;
        if (pending.misses > 0 || pending.gaps > 0)
            && now >= pending.last_event_ns + EVENT_PERIOD_NS
        {
            if pending.misses > 0 {
                sink.event(
                    LOG_WARNING,
                    format!("{} deadline misses", pending.misses),
                    log_time,
                )?;
            }
            if pending.gaps > 0 {
                sink.event(
                    LOG_WARNING,
                    format!("slave saw {} sample gaps (lost samples)", pending.gaps),
                    log_time,
                )?;
            }
            pending.misses = 0;
            pending.gaps = 0;
            pending.last_event_ns = now;
        }
        if got {
            last_sample_ns = Some(now);
        }
        if now >= next_flush {
            sink.flush()?;
            next_flush = now + FLUSH_PERIOD_NS;
        }
        if stop.requested() {
            sink.event(LOG_INFO, "recorder stopped by signal".into(), unix_ns())?;
            break;
        }
        // Both final samples are in; their processes publish their final
        // statistics just after, so wait for those too (briefly).
        let finished = master_final && slave_final && {
            let since = *finals_ns.get_or_insert(now);
            final_stats == ROLE_MASTER | ROLE_SLAVE || now > since + FINAL_STATS_WAIT_NS
        };
        if finished {
            sink.event(
                LOG_INFO,
                "run complete: master and slave final samples recorded".into(),
                unix_ns(),
            )?;
            break;
        }
        if let Some(last) = last_sample_ns
            && now.saturating_sub(last) > options.idle_timeout.as_nanos() as u64
        {
            sink.event(
                LOG_WARNING,
                format!(
                    "no samples for {:?}: peers gone, stopping",
                    options.idle_timeout
                ),
                unix_ns(),
            )?;
            break;
        }
        if last_sample_ns.is_none()
            && now.saturating_sub(started_ns) > options.start_timeout.as_nanos() as u64
        {
            counts.nothing_arrived = true;
            sink.event(
                LOG_ERROR,
                format!(
                    "no sample within {:?} of the start: no run on this run id",
                    options.start_timeout
                ),
                unix_ns(),
            )?;
            break;
        }
        // Falling behind (a lockstep run): drain again at once.
        let drained = counts.master_samples + counts.slave_samples - drained_before;
        if drained < buffer as u64 / 4 {
            std::thread::sleep(DRAIN_PERIOD);
        }
    }
    if let Some(line) = &mut status_line {
        line.finish(&status);
    }
    let failed = transport::failed_connections();
    if failed > 0 {
        sink.event(
            LOG_WARNING,
            format!("iceoryx2 gave up on {failed} connections to the run's ports: their samples were not received"),
            unix_ns(),
        )?;
    }
    let (cpu_ns, wall_ns) = cpu.elapsed();
    counts.cpu_percent = 100.0 * cpu_ns as f64 / wall_ns.max(1) as f64;
    let mut summary = BTreeMap::new();
    summary.insert(
        "cpu_percent".to_string(),
        format!("{:.2}", counts.cpu_percent),
    );
    for (key, value) in [
        ("master_samples", counts.master_samples),
        ("slave_samples", counts.slave_samples),
        ("stats_samples", counts.stats_samples),
        ("recorder_lost_master", counts.master_lost),
        ("recorder_lost_slave", counts.slave_lost),
        ("deadline_misses", counts.deadline_misses),
        ("slave_gaps", counts.slave_gaps),
        ("failed_connections", failed),
    ] {
        summary.insert(key.to_string(), value.to_string());
    }
    sink.metadata("tandem.recorder", summary)?;
    Ok(counts)
}
