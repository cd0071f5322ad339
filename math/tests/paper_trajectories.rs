//! The paper's runs hold their numbers: the reference loop of the paper's
//! config with the paper's and the comparison K, and of the softer object
//! with the paper's K, against the trajectories in
//! `fixtures/paper-trajectories.csv` (every 50th tick, the last, and every
//! tick where a side's mode changes). States and drive within 1e-12, the
//! control within what K makes of that, modes exact, the same ticks
//! changing mode.
//!
//! `TANDEM_BLESS=1 cargo test --release -p tandem --test paper_trajectories`
//! rewrites the fixture from the loop as it is; the largest difference from
//! the file it replaces, as a share of its tolerance, is printed first.

use nalgebra::DMatrix;
use std::path::{Path, PathBuf};
use tandem::gains::{K_COMPARISON, K_PAPER};
use tandem::loop_sim::{Dimensions, LoopSimulation, LoopTick};
use tandem::run_config::RunConfig;

const TOLERANCE: f64 = 1e-12;
const EVERY: u64 = 50;

fn repository() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/paper-trajectories.csv")
}

/// (run name, config, K): the three runs `./run.sh` makes of the family.
fn runs() -> Vec<(&'static str, &'static str, [f64; 4])> {
    vec![
        ("paper", "config/paper.toml", K_PAPER),
        ("comparison", "config/paper.toml", K_COMPARISON),
        ("soft-paper", "config/soft-object.toml", K_PAPER),
    ]
}

/// The rows the fixture keeps of one run: `name,k,` then the trace's row.
fn kept_rows(name: &str, config: &str, k: [f64; 4]) -> Vec<String> {
    let run = RunConfig::load_or_paper(Some(&repository().join(config))).unwrap();
    let dims = Dimensions::of(&run);
    let gain = DMatrix::from_row_slice(1, 4, &k);
    let ticks: Vec<LoopTick> = LoopSimulation::new(&run, &gain).collect();
    let last = ticks.len() - 1;
    (ticks.iter().enumerate())
        .filter(|&(i, tick)| {
            let changed =
                i > 0 && (ticks[i - 1].mode_x != tick.mode_x || ticks[i - 1].mode_y != tick.mode_y);
            tick.k % EVERY == 0 || i == last || changed
        })
        .map(|(_, tick)| format!("{name},{},{}", tick.k, dims.csv_row(tick)))
        .collect()
}

fn now() -> Vec<String> {
    (runs().into_iter())
        .flat_map(|(name, config, k)| kept_rows(name, config, k))
        .collect()
}

/// The largest difference of any value over its tolerance (at most 1 when
/// every value holds), or what differs besides numbers: the ticks kept or
/// a mode. States and the drive are held to [`TOLERANCE`]; v = u + K e to
/// what K makes of it, [`TOLERANCE`] (1 + 2 |K|_1), e being y - x.
fn compare(then: &[String], now: &[String], gains: &[(&str, f64)]) -> Result<f64, String> {
    let key = |row: &String| row.splitn(3, ',').take(2).collect::<Vec<_>>().join(",");
    let mut worst = 0.0f64;
    for (a, b) in then.iter().zip(now) {
        if key(a) != key(b) {
            return Err(format!(
                "row {} then, {} now: the ticks kept differ",
                key(a),
                key(b)
            ));
        }
        let gain = gains
            .iter()
            .find(|(name, _)| a.starts_with(&format!("{name},")));
        let v_tolerance = TOLERANCE * (1.0 + 2.0 * gain.map_or(0.0, |g| g.1));
        let fields = |row: &str| {
            row.split(',')
                .skip(2)
                .map(str::to_string)
                .collect::<Vec<_>>()
        };
        let (a, b) = (fields(a), fields(b));
        let modes = a.len() - 2;
        if a[modes..] != b[modes..] {
            return Err(format!(
                "modes {:?} then, {:?} now at {a:?}",
                &a[modes..],
                &b[modes..]
            ));
        }
        for (i, (x, y)) in a[..modes].iter().zip(&b[..modes]).enumerate() {
            let (x, y): (f64, f64) = (x.parse().unwrap(), y.parse().unwrap());
            let tolerance = if i == modes - 1 {
                v_tolerance
            } else {
                TOLERANCE
            };
            worst = worst.max((x - y).abs() / tolerance);
        }
    }
    Ok(worst)
}

fn gain_norms() -> Vec<(&'static str, f64)> {
    (runs().into_iter())
        .map(|(name, _, k)| (name, k.iter().map(|v| v.abs()).sum()))
        .collect()
}

#[test]
fn the_paper_s_runs_keep_their_trajectories() {
    let now = now();
    let text = std::fs::read_to_string(fixture()).unwrap_or_default();
    let then: Vec<String> = text.lines().skip(1).map(str::to_string).collect();
    if std::env::var_os("TANDEM_BLESS").is_some() {
        if !then.is_empty() {
            let moved = compare(&then, &now, &gain_norms());
            println!("against the fixture it replaces, of the tolerance: {moved:?}");
        }
        let header = format!(
            "run,k,{}",
            Dimensions {
                states: 4,
                inputs: 1
            }
            .csv_header()
        );
        std::fs::write(fixture(), [vec![header], now].concat().join("\n") + "\n").unwrap();
        return;
    }
    assert_eq!(then.len(), now.len(), "rows in {}", fixture().display());
    let worst = compare(&then, &now, &gain_norms()).unwrap();
    assert!(worst <= 1.0, "a value moved by {worst:.3} of its tolerance");
}
