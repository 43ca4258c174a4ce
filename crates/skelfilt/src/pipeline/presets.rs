//! Named presets: the configs users of other tools know, as TOML embedded from `config/presets/*.toml`.

use super::{ConfigError, Pipeline};

/// A named preset: a TOML config embedded in the crate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Preset {
    /// The name (`--preset NAME`).
    pub name: &'static str,
    /// One line saying what it reproduces.
    pub summary: &'static str,
    /// The TOML text.
    pub toml: &'static str,
}

macro_rules! preset_file {
    ($name:literal) => {
        include_str!(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../config/presets/",
            $name,
            ".toml"
        ))
    };
}

/// Every preset, in the order the CLI lists them.
pub const PRESETS: &[Preset] = &[
    Preset {
        name: "pose2sim",
        summary: "Pose2Sim: cubic gap filling under 20 frames, Butterworth 6 Hz zero-phase (order 4 overall)",
        toml: preset_file!("pose2sim"),
    },
    Preset {
        name: "biomech",
        summary: "gait lab: spline gap filling, Butterworth 6 Hz order 2 zero-phase",
        toml: preset_file!("biomech"),
    },
    Preset {
        name: "kinect",
        summary: "Kinect SDK: Holt double exponential with the SDK's default smoothing parameters",
        toml: preset_file!("kinect"),
    },
    Preset {
        name: "mediapipe",
        summary: "MediaPipe pose: One Euro, min_cutoff 0.1 Hz, beta 40, d_cutoff 1 Hz",
        toml: preset_file!("mediapipe"),
    },
    Preset {
        name: "kalman",
        summary: "robust constant-velocity Kalman filter with chi-square gating",
        toml: preset_file!("kalman"),
    },
    Preset {
        name: "imm",
        summary: "interacting multiple models: a calm and an agile Kalman model per coordinate, gated",
        toml: preset_file!("imm"),
    },
    Preset {
        name: "imm_smoother",
        summary: "the imm filter as a fixed-lag smoother: 10 frames of look-ahead, 2 % outliers expected",
        toml: preset_file!("imm_smoother"),
    },
    Preset {
        name: "imm_offline",
        summary: "the imm filter smoothed over the whole recording (offline), 2 % outliers expected",
        toml: preset_file!("imm_offline"),
    },
];

impl Preset {
    /// The preset called `name`.
    pub fn by_name(name: &str) -> Option<&'static Self> {
        PRESETS.iter().find(|p| p.name == name)
    }

    /// The preset's pipeline.
    ///
    /// # Errors
    /// [`ConfigError`] if the embedded TOML does not parse (a bug caught by the tests).
    pub fn pipeline(&self) -> Result<Pipeline, ConfigError> {
        Pipeline::from_toml(self.toml)
    }
}

impl Pipeline {
    /// Pose2Sim's default filtering: cubic gap filling of gaps under 20 frames, then a 4th-order zero-phase
    /// Butterworth low-pass at 6 Hz. Offline.
    ///
    /// # Panics
    /// Never: the preset is parsed in the tests.
    pub fn pose2sim() -> Self {
        Self::named("pose2sim")
    }

    /// Gait-lab processing: spline gap filling, then a 2nd-order zero-phase Butterworth at 6 Hz. Offline.
    ///
    /// # Panics
    /// Never: the preset is parsed in the tests.
    pub fn biomech() -> Self {
        Self::named("biomech")
    }

    /// The Kinect SDK's joint smoothing: Holt double exponential with the SDK defaults. Causal.
    ///
    /// # Panics
    /// Never: the preset is parsed in the tests.
    pub fn kinect() -> Self {
        Self::named("kinect")
    }

    /// MediaPipe's pose landmark smoothing: One Euro with `min_cutoff = 0.1`, `beta = 40`, `d_cutoff = 1`.
    /// Causal.
    ///
    /// # Panics
    /// Never: the preset is parsed in the tests.
    pub fn mediapipe() -> Self {
        Self::named("mediapipe")
    }

    /// A robust constant-velocity Kalman filter. Causal.
    ///
    /// # Panics
    /// Never: the preset is parsed in the tests.
    pub fn kalman() -> Self {
        Self::named("kalman")
    }

    #[track_caller]
    fn named(name: &str) -> Self {
        match Self::preset(name) {
            Ok(p) => p,
            Err(e) => panic!("built-in preset `{name}` does not parse: {e}"),
        }
    }
}
