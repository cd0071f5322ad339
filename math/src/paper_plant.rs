//! The paper's plant of `docs/model.md` from a family config's parameters:
//! matrices, cells and the mode of a state, from which the config builds
//! its model (`PwaModel::of_plant`). Everything here follows docs/model.md's
//! state order `s = [p1, v1, p2, v2]`, the order of the paper's matrices.

use nalgebra::{Matrix4, RowVector4, Vector4};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

/// A plant state `[p1, v1, p2, v2]`.
pub type State = Vector4<f64>;
/// A 1×4 state-feedback gain `K`.
pub type Gain = RowVector4<f64>;

/// Index of the position of mass m2, the coordinate the cells switch on.
pub const P2: usize = 2;
/// Index of the velocity of mass m2.
pub const V2: usize = 3;

/// Physical parameters of one mass–spring–damper pair (SI units).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantParams {
    pub m1: f64,
    pub m2: f64,
    /// Damper between the masses.
    pub c: f64,
    /// Damper from m1 to the environment (the paper's "c2").
    pub c1: f64,
    /// Spring between the masses.
    pub k: f64,
    /// Contact spring on m2 that engages for p2 > d2.
    pub k2: f64,
    /// Threshold where the contact spring engages.
    pub d2: f64,
}

impl PlantParams {
    /// The paper's §4.2 values.
    pub const PAPER: Self = Self {
        m1: 100.0,
        m2: 1.0,
        c: 2.0,
        c1: 2.0,
        k: 10.0,
        k2: 10.0,
        d2: 0.01,
    };

    /// Fields in a fixed order, named as in the config file.
    pub fn named_values(&self) -> [(&'static str, f64); 7] {
        [
            ("m1", self.m1),
            ("m2", self.m2),
            ("c", self.c),
            ("c1", self.c1),
            ("k", self.k),
            ("k2", self.k2),
            ("d2", self.d2),
        ]
    }

    /// A stable identity of these parameters, so that a gain made for one
    /// plant is not silently used on another. Hashes the exact bit patterns.
    pub fn fingerprint(&self) -> String {
        let mut hasher = Sha256::new();
        hasher.update(b"tandem.plant.v1");
        for (name, value) in self.named_values() {
            hasher.update(name.as_bytes());
            hasher.update(value.to_bits().to_le_bytes());
        }
        let digest = hasher.finalize();
        let hex: String = digest[..16].iter().map(|b| format!("{b:02x}")).collect();
        format!("sha256:{hex}")
    }
}

impl Default for PlantParams {
    fn default() -> Self {
        Self::PAPER
    }
}

/// The two affine modes of the plant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Mode {
    /// Mode 1: p2 <= d2, contact spring free.
    Free,
    /// Mode 2: p2 > d2, contact spring engaged.
    Engaged,
}

impl Mode {
    pub const ALL: [Mode; 2] = [Mode::Free, Mode::Engaged];

    /// Zero-based index into per-mode arrays.
    pub fn index(self) -> usize {
        match self {
            Mode::Free => 0,
            Mode::Engaged => 1,
        }
    }

    /// The paper's mode number, 1 or 2.
    pub fn number(self) -> u32 {
        self.index() as u32 + 1
    }

    /// The mode with the paper's number, 1 or 2.
    pub fn from_number(number: u32) -> Option<Mode> {
        match number {
            1 => Some(Mode::Free),
            2 => Some(Mode::Engaged),
            _ => None,
        }
    }

    pub fn other(self) -> Mode {
        match self {
            Mode::Free => Mode::Engaged,
            Mode::Engaged => Mode::Free,
        }
    }
}

/// A polyhedral cell `{ s | H^T s + h < 0 }` with one row (r_q = 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cell {
    pub normal: Vector4<f64>,
    pub offset: f64,
}

/// The PWA plant `s' = A_q s + b_q + B input` with its cells.
#[derive(Debug, Clone, PartialEq)]
pub struct Plant {
    pub params: PlantParams,
    a: [Matrix4<f64>; 2],
    affine: [Vector4<f64>; 2],
    input: Vector4<f64>,
    cells: [Cell; 2],
}

impl Plant {
    pub fn new(params: PlantParams) -> Self {
        let PlantParams {
            m1,
            m2,
            c,
            c1,
            k,
            k2,
            d2,
        } = params;
        #[rustfmt::skip]
        let a1 = Matrix4::new(
            0.0,      1.0,            0.0,      0.0,
            -k / m1,  -(c + c1) / m1, k / m1,   c / m1,
            0.0,      0.0,            0.0,      1.0,
            k / m2,   c / m2,         -k / m2,  -c / m2,
        );
        let mut a2 = a1;
        a2[(V2, P2)] = -(k + k2) / m2;
        Self {
            params,
            a: [a1, a2],
            affine: [Vector4::zeros(), Vector4::new(0.0, 0.0, 0.0, k2 * d2 / m2)],
            input: Vector4::new(0.0, 1.0 / m1, 0.0, 0.0),
            cells: [
                Cell {
                    normal: Vector4::new(0.0, 0.0, 1.0, 0.0),
                    offset: -d2,
                },
                Cell {
                    normal: Vector4::new(0.0, 0.0, -1.0, 0.0),
                    offset: d2,
                },
            ],
        }
    }

    /// A_q.
    pub fn a(&self, mode: Mode) -> &Matrix4<f64> {
        &self.a[mode.index()]
    }

    /// b_q.
    pub fn affine(&self, mode: Mode) -> &Vector4<f64> {
        &self.affine[mode.index()]
    }

    /// B.
    pub fn input_matrix(&self) -> &Vector4<f64> {
        &self.input
    }

    /// (H_q, h_q).
    pub fn cell(&self, mode: Mode) -> &Cell {
        &self.cells[mode.index()]
    }

    /// Signed distance of p2 above the contact threshold.
    pub fn gap(&self, state: &State) -> f64 {
        state[P2] - self.params.d2
    }

    /// The mode a state is in: mode 1 where p2 <= d2, mode 2 where p2 > d2.
    pub fn mode_of(&self, state: &State) -> Mode {
        if self.gap(state) > 0.0 {
            Mode::Engaged
        } else {
            Mode::Free
        }
    }

    /// The mode a trajectory leaving `state` enters: differs from
    /// [`Plant::mode_of`] only on the surface p2 = d2, where the direction of
    /// motion decides.
    pub fn entering_mode(&self, state: &State) -> Mode {
        let gap = self.gap(state);
        if gap > 0.0 || (gap == 0.0 && state[V2] > 0.0) {
            Mode::Engaged
        } else {
            Mode::Free
        }
    }

    /// The vector field `A_q s + b_q + B input` in the state's own mode.
    pub fn derivative(&self, state: &State, input: f64) -> State {
        let mode = self.mode_of(state);
        self.a(mode) * state + self.affine(mode) + self.input * input
    }
}

/// Drive of the master, `u(t) = amplitude * sin(omega t)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Drive {
    /// A_d (N).
    pub amplitude: f64,
    /// w (rad/s).
    pub omega: f64,
}

impl Drive {
    pub const PAPER: Self = Self {
        amplitude: 1.5,
        omega: 1.5,
    };

    pub fn at(&self, t: f64) -> f64 {
        self.amplitude * (self.omega * t).sin()
    }
}

impl Default for Drive {
    fn default() -> Self {
        Self::PAPER
    }
}
