//! A run on another object than its gain was made for, as `./run.sh` runs
//! it: the paper's K on a 4x softer object (config/soft-object.toml) runs
//! outside its certificate and says so at start, in the slave's stats and
//! in the recording; a robust K whose box holds the object runs inside it;
//! an object outside that box is refused unless overridden.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;
use tandem_format::read::Recording;
use tandem_testkit::{
    Launch, Master, Recorder, Scratch, Slave, SlaveReport, assert_refused, exclusive, read_report,
};

const LIMIT: Duration = Duration::from_secs(120);
const DURATION: f64 = 2.0;

fn soft_object() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/soft-object.toml")
}

/// `tandem-synth solve --method robust --uncertain BOX -o FILE`.
fn robust_gains(scratch: &Scratch, region: &str) -> PathBuf {
    let path = scratch.path("robust.toml");
    let out = Command::new(tandem_testkit::binaries::path("tandem-synth"))
        .args(["solve", "--method", "robust", "--uncertain", region, "-o"])
        .arg(&path)
        .output()
        .expect("tandem-synth runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    path
}

/// What one run on `config` with `gain` left: the slave's report, its
/// stderr and the recording.
struct Ran {
    report: SlaveReport,
    stderr: String,
    recording: Recording,
}

fn run_on(scratch: &Scratch, name: &str, config: &Path, gain: Gain) -> Ran {
    let run_id = format!("{}-{name}", scratch.id);
    let file = scratch.path(&format!("{name}.mcap"));
    let stats = scratch.path(&format!("{name}-slave.json"));
    let (gains, preset, allow_plant_mismatch) = gain.flags();
    let mut recorder = Recorder {
        config: Some(config.to_path_buf()),
        gains: gains.clone(),
        preset: preset.clone(),
        allow_plant_mismatch,
        ..Recorder::new(&run_id, file.clone())
    }
    .spawn();
    let mut slave = Slave {
        gains,
        preset,
        allow_plant_mismatch,
        duration: Some(DURATION),
        ..Slave::new(&run_id)
    };
    slave.run.config = Some(config.to_path_buf());
    let mut slave = slave.writing_stats(&stats).spawn_piped();
    let mut master = Master {
        duration: Some(DURATION),
        wait_subscribers: Some(2),
        ..Master::new(&run_id)
    };
    master.run.config = Some(config.to_path_buf());
    let mut master = master.spawn();
    assert!(master.wait(LIMIT).success());
    let status = slave.wait(LIMIT);
    let stderr = slave.stderr_text();
    assert!(status.success(), "{stderr}");
    assert!(recorder.wait(LIMIT).success());
    Ran {
        report: read_report(&stats),
        stderr,
        recording: Recording::load(&file).unwrap(),
    }
}

enum Gain {
    Preset(&'static str),
    File(PathBuf),
}

impl Gain {
    /// --gains, --preset, --allow-plant-mismatch (a preset is made for the
    /// paper's object, so another object needs the override).
    fn flags(&self) -> (Option<PathBuf>, Option<String>, bool) {
        match self {
            Gain::Preset(name) => (None, Some(name.to_string()), true),
            Gain::File(path) => (Some(path.clone()), None, false),
        }
    }
}

fn gains_metadata<'a>(ran: &'a Ran, entry: &str) -> &'a str {
    ran.recording.metadata["tandem.gains"][entry].as_str()
}

fn said_outside(ran: &Ran) -> bool {
    ran.recording
        .events
        .iter()
        .any(|e| e.message.contains("outside its gain's certificate"))
}

#[test]
fn the_papers_gain_on_a_softer_object_says_it_runs_without_a_certificate() {
    let _machine = exclusive();
    let scratch = Scratch::new("soft-paper");
    let ran = run_on(&scratch, "paper", &soft_object(), Gain::Preset("paper"));
    assert!(!ran.report.object_certified);
    assert!(
        ran.report
            .certificate
            .starts_with("outside its certificate"),
        "{}",
        ran.report.certificate
    );
    assert!(
        ran.stderr
            .contains("warning: the gain runs outside its certificate"),
        "{}",
        ran.stderr
    );
    assert_eq!(gains_metadata(&ran, "object_certified"), "false");
    assert!(said_outside(&ran), "{:?}", ran.recording.events);
    // Stable all the same: uncertified is not unstable.
    assert!(ran.report.final_error_norm.unwrap().is_finite());
}

#[test]
fn a_robust_gain_whose_box_holds_the_object_runs_certified_and_refuses_one_outside_it() {
    let _machine = exclusive();
    let scratch = Scratch::new("soft-robust");
    let robust = robust_gains(&scratch, "k=2.5:10");
    let ran = run_on(
        &scratch,
        "robust",
        &soft_object(),
        Gain::File(robust.clone()),
    );
    assert!(ran.report.object_certified, "{}", ran.report.certificate);
    assert!(
        ran.report.certificate.starts_with("certified: in the box"),
        "{}",
        ran.report.certificate
    );
    assert!(
        !ran.stderr.contains("warning: the gain runs"),
        "{}",
        ran.stderr
    );
    assert_eq!(gains_metadata(&ran, "object_certified"), "true");
    assert!(gains_metadata(&ran, "certified_box").contains("k=2.5:10"));
    assert!(!said_outside(&ran), "{:?}", ran.recording.events);

    let stiff = scratch.path("stiff.toml");
    let text = std::fs::read_to_string(soft_object()).unwrap();
    std::fs::write(&stiff, text.replace("k = 2.5 ", "k = 20.0 ")).unwrap();
    let mut refused = Slave {
        gains: Some(robust),
        ..Slave::new(&format!("{}-stiff", scratch.id))
    };
    refused.run.config = Some(stiff);
    assert_refused(&refused, "k = 20 is outside 2.5..10");
}
