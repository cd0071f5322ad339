//! Links the system's OpenBLAS (BLAS and LAPACK for Clarabel's SDP path),
//! found by pkg-config as Debian's libopenblas-dev installs it.

fn main() {
    if let Err(error) = pkg_config::Config::new().probe("openblas") {
        eprintln!(
            "tandem-synth needs OpenBLAS: install libopenblas-dev and pkg-config \
             (scripts/setup.sh does): {error}"
        );
        std::process::exit(1);
    }
}
