//! A peer of another build is refused by name, with exit 2, and the bridge
//! stops: its frames are never published into the local services. The peer
//! here is a plain Zenoh session sending frames in the wire format
//! (`[name length][name][size: u32 LE][bytes]`, bridge/src/frame.rs) with
//! the layout another build would have.

use std::net::TcpListener;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use zenoh::Wait;

/// A frame as another build would send it.
fn frame(name: &str, payload: &[u8]) -> Vec<u8> {
    let mut bytes = vec![name.len() as u8];
    bytes.extend_from_slice(name.as_bytes());
    bytes.extend_from_slice(&(payload.len() as u32).to_le_bytes());
    bytes.extend_from_slice(payload);
    bytes
}

fn free_port() -> u16 {
    let listener = TcpListener::bind("127.0.0.1:0").expect("a free port");
    listener.local_addr().unwrap().port()
}

/// Starts a slave-side bridge, sends it `bad` until it exits; its exit code
/// and stderr.
fn bridge_meets(test: &str, bad: &[u8]) -> (Option<i32>, String) {
    let run_id = format!("peer-{test}-{}", std::process::id());
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let mut bridge = Command::new(env!("CARGO_BIN_EXE_tandem-bridge"))
        .args([
            "--side", "slave", "--run-id", &run_id, "--listen", &endpoint,
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("tandem-bridge starts");
    let mut config = zenoh::Config::default();
    config
        .insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    config.insert_json5("mode", "\"peer\"").unwrap();
    config
        .insert_json5("connect/endpoints", &format!("[{endpoint:?}]"))
        .unwrap();
    let session = zenoh::open(config).wait().expect("a Zenoh session");
    let publisher = session
        .declare_publisher(format!("tandem/{run_id}/to-slave-host"))
        .wait()
        .unwrap();
    let started = Instant::now();
    let status = loop {
        if let Some(status) = bridge.try_wait().unwrap() {
            break status;
        }
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "the bridge never refused the peer"
        );
        publisher.put(bad.to_vec()).wait().unwrap();
        std::thread::sleep(Duration::from_millis(50));
    };
    let mut stderr = String::new();
    use std::io::Read;
    bridge
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut stderr)
        .unwrap();
    eprintln!("{stderr}");
    (status.code(), stderr)
}

#[test]
fn a_sample_of_another_size_is_refused_by_name_with_exit_2() {
    // The current name, but 8 bytes: another build's layout under it.
    let name = tandem_runtime::wire::MASTER_SAMPLE_TYPE;
    let (code, stderr) = bridge_meets("size", &frame(name, &[0; 8]));
    assert_eq!(code, Some(2), "{stderr}");
    assert!(stderr.contains(name), "{stderr}");
    assert!(stderr.contains("8 bytes"), "{stderr}");
    assert!(stderr.contains("another build"), "{stderr}");
}

#[test]
fn a_sample_type_this_build_lacks_is_refused_by_name_with_exit_2() {
    let name = "tandem.MasterSample.v9";
    let (code, stderr) = bridge_meets("name", &frame(name, &[0; 120]));
    assert_eq!(code, Some(2), "{stderr}");
    assert!(stderr.contains(name), "{stderr}");
    assert!(stderr.contains("another build"), "{stderr}");
    assert!(
        stderr.contains(tandem_runtime::wire::MASTER_SAMPLE_TYPE),
        "names what it has: {stderr}"
    );
}
