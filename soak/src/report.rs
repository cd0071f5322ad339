//! The soak's figures, gathered from the processes' outputs, its gates,
//! and the one block (and JSON) that shows them.

use crate::Args;
use crate::attribution::{Episode, episodes};
use crate::gates::{Envelope, Gate, Verdict, bulk_gate, tail_gate};
use crate::processes::Outputs;
use std::path::Path;
use tandem_analysis::error_bound::{AgainstBound, ROUND_OFF_ULPS, round_off_floor};
use tandem_analysis::held_bound::{self, held_run_to_bound};
use tandem_cli::Failure;
use tandem_probe::ProbeReport;
use tandem_runtime::stats_json::{MasterReport, SlaveReport};

/// |e| at the end of the run must be below this (the paper gain reaches
/// ~1e-12 by 20 s).
const CONVERGED: f64 = 1e-6;

fn read<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, Failure> {
    tandem_runtime::stats_json::read(path)
}

pub struct Figures {
    pub expected: u64,
    pub slave: SlaveReport,
    pub master: MasterReport,
    pub probe: ProbeReport,
    pub episodes: Vec<Episode>,
    /// The master's overruns, attributed the same way: the control.
    pub master_episodes: Vec<Episode>,
    pub recorded_master: u64,
    pub recorded_slave: u64,
    pub recorder_lost: u64,
    pub recording_complete: bool,
    /// `tandem-recorder verify`'s verdict on the recording (Err: why it
    /// has none).
    pub verdict: Result<Verified, String>,
    pub recorder_cpu: String,
    /// `--late-input hold`: the certificate's budget of held ticks.
    pub held_budget: Option<crate::held::HeldBudget>,
    /// A gains file's run: its certified envelope at the run's end (Err:
    /// why it has none). None for the paper's K, held to [`CONVERGED`].
    pub envelope_at_end: Option<Result<f64, String>>,
    /// The master's largest |x_i|: the scale of the error's round-off.
    pub master_state_high: f64,
    pub residents: Vec<crate::memory::Resident>,
}

impl Figures {
    pub fn gather(
        args: &Args,
        outputs: &Outputs,
        held_budget: Option<crate::held::HeldBudget>,
    ) -> Result<Self, Failure> {
        let slave: SlaveReport = read(&outputs.slave_json)?;
        let master: MasterReport = read(&outputs.master_json)?;
        let probe: ProbeReport = read(&outputs.probe_json)?;
        let unreadable = |e: tandem_format::read::ReadError| Failure::runtime(e.to_string());
        let header = tandem_format::read::header(&outputs.mcap).map_err(unreadable)?;
        let mut visit = (
            tandem_analysis::figures::Figures::default(),
            tandem_analysis::verify::Verifier::new(&header),
        );
        let fields =
            tandem_format::ticks::ChannelFields::of_file(&header).map_err(Failure::runtime)?;
        let recording =
            tandem_format::read::read(&outputs.mcap, &fields, &mut visit).map_err(unreadable)?;
        let (figures, verifier) = visit;
        let metrics = figures.metrics(&recording);
        let (verdict, bound) = verified(verifier, &outputs.mcap, &recording, &metrics);
        let envelope_at_end = args.gains.as_ref().map(|_| bound.and_then(|at_end| at_end));
        let period_ns = tandem_runtime::clock::period_ns(args.rate);
        let master_episodes = episodes(&master.overruns_listed, &probe, period_ns);
        let episodes = episodes(&slave.misses, &probe, period_ns);
        let recorder_cpu = recording
            .metadata
            .get(tandem_format::metadata::RECORDER)
            .and_then(|m| m.get(tandem_format::metadata::CPU_PERCENT))
            .cloned()
            .unwrap_or_else(|| "?".into());
        Ok(Self {
            expected: (args.seconds * args.rate).round() as u64 + 1,
            recorded_master: metrics.master_samples,
            recorded_slave: metrics.samples as u64,
            recorder_lost: metrics.lost_samples,
            recording_complete: recording.complete(),
            verdict,
            envelope_at_end,
            master_state_high: metrics.master_state_high,
            recorder_cpu,
            slave,
            master,
            probe,
            episodes,
            master_episodes,
            held_budget,
            residents: outputs.residents.clone(),
        })
    }

    pub fn unexplained(&self) -> u64 {
        unexplained(&self.episodes)
    }

    /// Where the platform stood, with the control G1 measures noise by.
    fn envelope(&self, args: &Args) -> Envelope {
        if self.in_envelope(args) {
            Envelope::Inside
        } else {
            Envelope::Outside {
                control_unexplained: unexplained(&self.master_episodes),
            }
        }
    }

    /// The probe's worst CPU figure for `pick` (p50 or p99, µs).
    fn probe_worst(&self, pick: impl Fn(&tandem_probe::CpuFigures) -> f64) -> f64 {
        self.probe.cpus.iter().map(pick).fold(0.0, f64::max)
    }

    /// Cycles that saw page faults while a probe thread was stalled too
    /// (in the two periods before the cycle noticed).
    fn faults_in_stalls(&self, times: &[u64], period_ns: u64) -> usize {
        times
            .iter()
            .filter(|&&t| {
                self.probe
                    .stall_overlapping(t.saturating_sub(2 * period_ns), t)
                    .is_some()
            })
            .count()
    }

    fn in_envelope(&self, args: &Args) -> bool {
        self.probe.worst_share_over_period() <= args.envelope_share
            && self.probe.max_stall_us() <= args.envelope_stall_ms * 1e3
    }
}

fn unexplained(episodes: &[Episode]) -> u64 {
    episodes.iter().filter(|e| !e.explained()).count() as u64
}

/// What `tandem-recorder verify` says of the recording, in brief.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Verified {
    pub compared: u64,
    pub identical: u64,
    pub passed: bool,
    /// "replay N of M identical; timing inside (...)" or why not.
    pub said: String,
}

/// `tandem-recorder verify` on the recording: the replay and the timing
/// against the gain's certificate.
/// Also the certified bound on |e| at the run's end, or why none: the
/// on-time certificate's, or where answers were held the held-input
/// certificate's for the longest held run, as `report` draws them.
type BoundAtEnd = Result<Result<f64, String>, String>;

fn verified(
    verifier: tandem_analysis::verify::Verifier,
    mcap: &std::path::Path,
    info: &tandem_format::read::FileInfo,
    metrics: &tandem_analysis::figures::Metrics,
) -> (Result<Verified, String>, BoundAtEnd) {
    let verdict = match verifier.finish(info, tandem_analysis::verify::certified_budget) {
        Ok(verdict) => verdict,
        Err(e) => return (Err(e.to_string()), Err(e.to_string())),
    };
    let t_end = metrics.first_error_t.unwrap_or(0.0) + metrics.duration_s;
    let bound = metrics.clone().with_verdict(&verdict);
    let at_end = match (bound.error_bound, held_run_to_bound(&verdict.timing)) {
        (Some(bound), _) => Ok(bound.at(t_end)),
        (None, Some(n)) => (held_bound::of_file(mcap, info, n))
            .map(|held| held.summary.final_bound)
            .map_err(|why| format!("no held-input bound: {why}")),
        (None, None) => Err((bound.error_bound_missing).unwrap_or_else(|| "no bound".into())),
    };
    (Ok(said(&verdict)), Ok(at_end))
}

fn said(verdict: &tandem_analysis::verify::Verdict) -> Verified {
    let r = &verdict.replay;
    let replay = match &r.first_divergence {
        None => format!("replay {} of {} identical", r.identical, r.compared),
        Some(d) => format!(
            "replay diverges at tick {} ({} {})",
            d.tick, d.topic, d.field
        ),
    };
    let t = &verdict.timing;
    let timing = match &t.why {
        None => format!(
            "timing inside (held {}, safe {} <= N_max {})",
            t.longest_held_run,
            t.longest_safe_run,
            t.max_held.unwrap_or(0)
        ),
        Some(why) => format!("timing outside: {why}"),
    };
    Verified {
        compared: r.compared,
        identical: r.identical,
        passed: verdict.passed,
        said: format!("{}: {replay}; {timing}", verdict.verdict),
    }
}

/// G0: the error converged (on-time semantics: every run must): the
/// paper's K below [`CONVERGED`], a gains file's K under its certified
/// envelope at the end or at round-off (a slower gain is not held to the
/// paper's; a faster one's envelope falls below what doubles resolve).
fn convergence_gate(f: &Figures) -> Gate {
    let final_error = f.slave.final_error_norm.unwrap_or(f64::NAN);
    convergence(final_error, f.envelope_at_end.as_ref(), f.master_state_high)
}

/// The convergence gate of a final error, the envelope at the end (if the
/// run has a gains file) and the master's largest |x_i|.
fn convergence(
    final_error: f64,
    envelope_at_end: Option<&Result<f64, String>>,
    state_high: f64,
) -> Gate {
    let (threshold, ok) = match envelope_at_end {
        None => (format!("|e| < {CONVERGED:.0e}"), final_error < CONVERGED),
        Some(Ok(bound)) => {
            let judged = AgainstBound::judge(final_error, *bound, state_high);
            let floor = round_off_floor(state_high);
            (
                format!(
                    "|e| <= the certified envelope at the end, {bound:.3e}, or round-off, \
                     {floor:.1e} = {ROUND_OFF_ULPS} ε max|x|"
                ),
                judged.inside(),
            )
        }
        Some(Err(why)) => (format!("a certified envelope: none, {why}"), false),
    };
    Gate::check(
        "G0",
        "synchronization converged",
        threshold,
        format!("{final_error:.3e}"),
        ok,
    )
}

/// G0: the counts that must be exact on any host.
fn deterministic_gates(f: &Figures, period_ns: u64) -> Vec<Gate> {
    let s = &f.slave;
    let m = &f.master;
    let verify_passed = matches!(&f.verdict, Ok(v) if v.passed && v.compared == f.expected);
    let every_sample = f.recording_complete
        && f.recorded_master == f.expected
        && f.recorded_slave == f.expected
        && f.recorder_lost == 0
        && verify_passed;
    let verify = match &f.verdict {
        Ok(v) => format!("verify: {}", v.said),
        Err(why) => format!("verify: {why}"),
    };
    // iceoryx2 0.10 allocates one Rc per loaned sample: at most one per
    // published sample (answers or ticks, plus the once-a-second stats).
    let published_bound = |cycles: u64| cycles + cycles / 100 + 10;
    let g = |name: &str, threshold: &str, observed: String, ok: bool| {
        Gate::check("G0", name, threshold.to_string(), observed, ok)
    };
    vec![
        g(
            "every tick answered",
            &format!("{} cycles", f.expected),
            s.counters.cycles.to_string(),
            s.counters.cycles == f.expected,
        ),
        g(
            "no lost samples",
            "0",
            s.counters.lost_samples.to_string(),
            s.counters.lost_samples == 0,
        ),
        g(
            "master never missing (1 s)",
            "0 watchdog trips",
            s.counters.watchdog_trips.to_string(),
            s.counters.watchdog_trips == 0,
        ),
        g(
            "MCAP complete, every sample recorded, verify passes",
            &format!(
                "{} + {} samples, complete, replay {} identical, timing inside",
                f.expected, f.expected, f.expected
            ),
            format!(
                "{} + {}, {} missing, complete {}, {verify}",
                f.recorded_master, f.recorded_slave, f.recorder_lost, f.recording_complete
            ),
            every_sample,
        ),
        zero_in_both("heap allocations in the loops (ours)", "0 + 0", f, |u| {
            u.loop_allocations
        }),
        g(
            "iceoryx2 allocations",
            "<= 1 per published sample",
            format!(
                "master {} for {} ticks, slave {} for {} answers",
                m.usage.loop_transport_allocations,
                m.counters.cycles,
                s.usage.loop_transport_allocations,
                s.counters.cycles
            ),
            m.usage.loop_transport_allocations <= published_bound(m.counters.cycles)
                && s.usage.loop_transport_allocations <= published_bound(s.counters.cycles),
        ),
        zero_in_both("iceoryx2 connections kept", "0 given up", f, |u| {
            u.failed_connections
        }),
        fault_gate(f, period_ns),
    ]
}

/// G0: a count of master's and slave's usage that must be 0 in both.
fn zero_in_both(
    name: &str,
    threshold: &str,
    f: &Figures,
    pick: impl Fn(&tandem_runtime::stats_json::LoopUsageReport) -> u64,
) -> Gate {
    let (master, slave) = (pick(&f.master.usage), pick(&f.slave.usage));
    Gate::check(
        "G0",
        name,
        threshold.to_string(),
        format!("master {master} + slave {slave}"),
        master + slave == 0,
    )
}

/// Page faults after warm-up: none. Master and slave lock their memory
/// and warm up past their first statistics loan, so a fault means the loop
/// touched new memory. How many fell in a host stall is shown, to tell a
/// kernel-side cause apart when one appears.
fn fault_gate(f: &Figures, period_ns: u64) -> Gate {
    let (m, s) = (&f.master, &f.slave);
    let in_stalls = f.faults_in_stalls(&m.usage.loop_page_fault_times_ns, period_ns)
        + f.faults_in_stalls(&s.usage.loop_page_fault_times_ns, period_ns);
    Gate::check(
        "G0",
        "page faults in the loops after warm-up",
        "0 + 0".into(),
        format!(
            "master {} + slave {} (cycles with faults: {} + {}, {in_stalls} during a host stall)",
            m.usage.loop_page_faults,
            s.usage.loop_page_faults,
            m.usage.loop_page_fault_times_ns.len(),
            s.usage.loop_page_fault_times_ns.len()
        ),
        m.usage.loop_page_faults + s.usage.loop_page_faults == 0,
    )
}

pub fn gates(args: &Args, f: &Figures) -> Vec<Gate> {
    let period_ns = tandem_runtime::clock::period_ns(args.rate);
    let mut gates = deterministic_gates(f, period_ns);
    match &f.held_budget {
        // Held ticks kick the error whenever the host stalls the slave, up
        // to the run's last second: the certificate judges them, and with
        // a gains file |e| against its bound (the held-input one where
        // answers were held), not against a fixed threshold.
        Some(budget) => {
            gates.push(crate::held::gate(budget, &f.slave));
            if f.envelope_at_end.is_some() {
                gates.push(convergence_gate(f));
            }
        }
        None => gates.push(convergence_gate(f)),
    }
    let in_envelope = f.in_envelope(args);
    gates.push(tail_gate(
        f.unexplained(),
        f.slave.counters.cycles,
        args.miss_budget,
        f.envelope(args),
    ));
    let probe_p50 = f.probe_worst(|c| c.p50_us);
    let probe_p99 = f.probe_worst(|c| c.p99_us);
    gates.push(bulk_gate(
        "G2",
        "master wake-up p50 vs probe",
        f.master.jitter_us.p50_us,
        probe_p50,
        args.p50_margin_us,
    ));
    gates.push(bulk_gate(
        "G2",
        "master wake-up p99 vs probe",
        f.master.jitter_us.p99_us,
        probe_p99,
        args.p99_margin_us,
    ));
    gates.push(bulk_gate(
        "G2",
        "slave latency p99 vs probe",
        f.slave.latency_us.p99_us,
        probe_p99,
        args.p99_margin_us,
    ));
    let mut envelope = Gate::check(
        "G3",
        "platform envelope (probe)",
        format!(
            "<= {:.0e} of wake-ups a period late, no stall > {} ms",
            args.envelope_share, args.envelope_stall_ms
        ),
        format!(
            "{:.1e}, worst stall {:.1} ms",
            f.probe.worst_share_over_period(),
            f.probe.max_stall_us() / 1e3
        ),
        in_envelope,
    );
    if !in_envelope {
        // Out of envelope is a finding about the host, not a failure.
        envelope.verdict = Verdict::Inconclusive;
    }
    gates.push(envelope);
    gates.extend(crate::memory::gate(&f.residents, args.seconds));
    if args.strict {
        let misses = f.slave.counters.deadline_misses;
        let limit = (args.miss_budget * f.slave.counters.cycles as f64).floor() as u64;
        gates.push(Gate::check(
            "strict",
            "all deadline misses, explained or not",
            format!("<= {limit} ({:.0e} of cycles)", args.miss_budget),
            misses.to_string(),
            misses <= limit,
        ));
    }
    gates
}

fn verdict_word(v: Verdict) -> &'static str {
    match v {
        Verdict::Pass => "PASS",
        Verdict::Fail => "FAIL",
        Verdict::Inconclusive => "INCONCLUSIVE",
    }
}

pub fn print(args: &Args, run_id: &str, f: &Figures, gates: &[Gate]) {
    let p = &f.probe;
    println!(
        "== tandem-soak {run_id}: {} s at {} Hz",
        args.seconds, args.rate
    );
    println!(
        "platform: kernel {}, cpuidle {}, steal {}",
        p.platform.kernel,
        p.platform.cpuidle_driver,
        p.steal_ms
            .map_or("not reported".into(), |ms| format!("{ms} ms over the run"))
    );
    println!(
        "probe (phase {}, {}, {}, memory {}):",
        p.phase,
        if p.every > 1 {
            format!("one deadline in {} periods", p.every)
        } else {
            "every period".to_string()
        },
        p.wait,
        if p.mlocked { "locked" } else { "not locked" }
    );
    for c in &p.cpus {
        println!(
            "  cpu {}: p50 {:.0} µs, p99 {:.0} µs, p99.9 {:.0} µs, max {:.0} µs; >1 period {} ({:.1e})",
            c.cpu,
            c.p50_us,
            c.p99_us,
            c.p999_us,
            c.max_us,
            c.over_period,
            c.share_over_period()
        );
    }
    println!("  {}", p.verdict);
    print_loop(f);
    println!("gates:");
    for g in gates {
        println!(
            "  {:<12} {} {}: {} (threshold {})",
            verdict_word(g.verdict),
            g.id,
            g.name,
            g.observed,
            g.threshold
        );
    }
    print_worst(f);
    let failed = gates.iter().any(|g| g.verdict == Verdict::Fail);
    println!(
        "tandem-soak: {}",
        if failed { "FAILED (exit 4)" } else { "passed" }
    );
}

/// "master 3.10 at 60 s, at most 3.10 from then to the end, ..." for each.
fn resident_line(residents: &[crate::memory::Resident]) -> String {
    let mb = |b: Option<u64>| b.map_or("-".into(), |b| format!("{:.2}", b as f64 / 1e6));
    let each: Vec<String> = residents
        .iter()
        .map(|r| {
            format!(
                "{} {} at {:.0} s, at most {} from then to the end, {} at the end (max {}; \
                 files {} and shared {} at {:.0} s, {} and {} at the end)",
                r.process.trim_start_matches("tandem-"),
                mb(r.at_settled),
                crate::memory::SETTLED_S,
                mb(r.max_settled_to_end),
                mb(r.at_end),
                mb(Some(r.max)),
                mb(r.file_at_settled),
                mb(r.shared_at_settled),
                crate::memory::SETTLED_S,
                mb(r.file_at_end),
                mb(r.shared_at_end),
            )
        })
        .collect();
    each.join("; ")
}

fn print_loop(f: &Figures) {
    let (s, m) = (&f.slave, &f.master);
    println!("loop:");
    println!("  slave latency (µs)      {}", s.latency_us);
    println!(
        "  master wake-up (µs)     {}; overruns {}",
        m.jitter_us, m.counters.overruns
    );
    println!(
        "  CPU                     master {:.1} %, slave {:.1} %, recorder {} %",
        m.cpu_percent, s.cpu_percent, f.recorder_cpu
    );
    println!("  resident memory (MB)    {}", resident_line(&f.residents));
    println!(
        "  wait                    master {}; slave {}",
        m.wait, s.wait
    );
    let explained = f.episodes.len() as u64 - f.unexplained();
    println!(
        "  deadline misses         {} (one period), {} episodes: {explained} explained by the probe, {} unexplained{}",
        s.counters.deadline_misses,
        f.episodes.len(),
        f.unexplained(),
        if s.misses_not_listed > 0 {
            format!(" ({} misses not listed)", s.misses_not_listed)
        } else {
            String::new()
        }
    );
    let control = unexplained(&f.master_episodes);
    println!(
        "  master overruns         {} episodes: {} explained by the probe, {control} unexplained{}",
        f.master_episodes.len(),
        f.master_episodes.len() as u64 - control,
        if m.overruns_not_listed > 0 {
            format!(" ({} overruns not listed)", m.overruns_not_listed)
        } else {
            String::new()
        }
    );
}

fn print_worst(f: &Figures) {
    let mut worst: Vec<&Episode> = f.episodes.iter().collect();
    worst.sort_by(|a, b| b.worst_latency_us.total_cmp(&a.worst_latency_us));
    if !worst.is_empty() {
        println!("worst miss episodes:");
    }
    for e in worst.iter().take(10) {
        println!(
            "  tick {:>7} ({} late): {:.0} µs; probe {}",
            e.first_seq,
            e.misses,
            e.worst_latency_us,
            match (e.probe_stall_us, e.probe_stall_cpu) {
                (Some(us), Some(cpu)) => format!("stalled {us:.0} µs on cpu {cpu} (explained)"),
                _ => "saw no stall (unexplained)".to_string(),
            }
        );
    }
}

/// The soak's JSON: the figures and the gates. The slave's miss list and
/// the probe's stall list are in their own files and left empty here.
#[derive(serde::Serialize)]
struct SoakJson<'a> {
    run_id: &'a str,
    seconds: f64,
    rate_hz: f64,
    probe: ProbeReport,
    slave: SlaveReport,
    master: MasterReport,
    episodes: &'a [Episode],
    unexplained_episodes: u64,
    master_unexplained_episodes: u64,
    held_budget: &'a Option<crate::held::HeldBudget>,
    verify: Result<&'a Verified, &'a String>,
    resident_memory: &'a [crate::memory::Resident],
    gates: &'a [Gate],
    passed: bool,
}

pub fn write_json(
    path: &Path,
    args: &Args,
    run_id: &str,
    f: &Figures,
    gates: &[Gate],
) -> Result<(), Failure> {
    let json = SoakJson {
        run_id,
        seconds: args.seconds,
        rate_hz: args.rate,
        probe: ProbeReport {
            stalls: Vec::new(),
            ..f.probe.clone()
        },
        slave: SlaveReport {
            misses: Vec::new(),
            ..f.slave.clone()
        },
        master: MasterReport {
            overruns_listed: Vec::new(),
            ..f.master.clone()
        },
        episodes: &f.episodes,
        unexplained_episodes: f.unexplained(),
        master_unexplained_episodes: unexplained(&f.master_episodes),
        held_budget: &f.held_budget,
        verify: f.verdict.as_ref(),
        resident_memory: &f.residents,
        gates,
        passed: !gates.iter().any(|g| g.verdict == Verdict::Fail),
    };
    tandem_runtime::cli::write_json(path, &json)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_error_at_round_off_under_an_envelope_below_it_converged_and_one_above_did_not() {
        // Chua's incremental gain after 25 s at 1 kHz (max |x| about 2.5).
        let envelope = Ok(5.109e-24);
        let at_round_off = convergence(3.789e-15, Some(&envelope), 2.5);
        assert_eq!(at_round_off.verdict, Verdict::Pass, "{at_round_off:?}");
        assert!(at_round_off.threshold.contains("round-off"));
        let above = convergence(1e-9, Some(&envelope), 2.5);
        assert_eq!(above.verdict, Verdict::Fail, "{above:?}");
        let none = convergence(1e-9, Some(&Err("no certificate".into())), 2.5);
        assert_eq!(none.verdict, Verdict::Fail);
        assert_eq!(convergence(1e-9, None, 2.5).verdict, Verdict::Pass);
        assert_eq!(convergence(f64::NAN, None, 2.5).verdict, Verdict::Fail);
    }
}
