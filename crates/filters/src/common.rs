//! Types shared by every filter: provenance flags, samples, the filter trait, timestamps and gap handling.

/// Where an output sample came from. Stored as one byte per sample at every edge (files, wire, numpy).
///
/// Every output of every stage carries one of these, so a user can always tell a measured coordinate from
/// one the system made up.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, PartialOrd, Ord)]
#[repr(u8)]
pub enum Provenance {
    /// The input value, passed through unchanged.
    #[default]
    Measured = 0,
    /// A filtered (smoothed) version of a measured input.
    Filtered = 1,
    /// Filled into a gap by an offline method (interpolation, low-rank completion) from data on both sides.
    Filled = 2,
    /// Predicted by a causal filter across a short gap (hold or extrapolation), no measurement this frame.
    Predicted = 3,
    /// The input was judged an outlier (gate, Hampel) and replaced.
    Rejected = 4,
    /// No value could be produced: the output is `NaN` (gap longer than the filter's `max_gap`, or no data yet).
    Missing = 5,
}

impl Provenance {
    /// All flags, in code order.
    pub const ALL: [Self; 6] = [
        Self::Measured,
        Self::Filtered,
        Self::Filled,
        Self::Predicted,
        Self::Rejected,
        Self::Missing,
    ];

    /// The flag's code (`0..=5`), as written in provenance files and on the wire.
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// The flag for a code, or `None` for an unknown code.
    pub const fn from_code(code: u8) -> Option<Self> {
        match code {
            0 => Some(Self::Measured),
            1 => Some(Self::Filtered),
            2 => Some(Self::Filled),
            3 => Some(Self::Predicted),
            4 => Some(Self::Rejected),
            5 => Some(Self::Missing),
            _ => None,
        }
    }

    /// Lower-case name used in files and configs (`"measured"`, `"filtered"`, ...).
    pub const fn name(self) -> &'static str {
        match self {
            Self::Measured => "measured",
            Self::Filtered => "filtered",
            Self::Filled => "filled",
            Self::Predicted => "predicted",
            Self::Rejected => "rejected",
            Self::Missing => "missing",
        }
    }

    /// `true` when the sample carries a value (every flag but [`Provenance::Missing`]).
    pub const fn has_value(self) -> bool {
        !matches!(self, Self::Missing)
    }

    /// `true` when the value was made up rather than measured ([`Provenance::Filled`], [`Provenance::Predicted`],
    /// [`Provenance::Rejected`] and replaced): an origin that smoothing or interpolating the value keeps.
    pub const fn is_made_up(self) -> bool {
        matches!(self, Self::Filled | Self::Predicted | Self::Rejected)
    }
}

/// One output sample: a value and where it came from. `value` is `NaN` exactly when `flag` is
/// [`Provenance::Missing`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// The output value (`NaN` when missing).
    pub value: f64,
    /// Where the value came from.
    pub flag: Provenance,
}

impl Sample {
    /// A missing output: `NaN` flagged [`Provenance::Missing`].
    pub const MISSING: Self = Self {
        value: f64::NAN,
        flag: Provenance::Missing,
    };

    /// A sample with the given value and flag.
    pub const fn new(value: f64, flag: Provenance) -> Self {
        Self { value, flag }
    }
}

/// A causal filter of one scalar channel.
///
/// `step` cannot fail: parameters were validated when the filter was built. A `NaN` input is a missing sample
/// and is handled by the filter's [`GapPolicy`]; a repeated or backward timestamp returns the previous output and
/// is counted in [`ScalarFilter::stale_timestamps`].
pub trait ScalarFilter {
    /// Feeds one sample taken at `t_ns` (nanoseconds, any epoch) and returns the filtered output.
    fn step(&mut self, t_ns: i64, x: f64) -> Sample;

    /// Clears the state, as if no sample had been seen. Parameters and counters of stale timestamps are kept.
    fn reset(&mut self);

    /// How many samples were ignored because their timestamp did not advance.
    fn stale_timestamps(&self) -> u64;
}

/// Outcome of [`FrameClock::tick`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Tick {
    /// The first timestamp since construction or reset: there is no time step yet.
    First,
    /// The timestamp advanced by `dt` seconds (`dt > 0`).
    Advance {
        /// Seconds since the previous accepted timestamp.
        dt: f64,
    },
    /// The timestamp equals or precedes the previous one: the sample must be ignored.
    Stale,
}

/// Tracks the last accepted timestamp and counts repeated or backward ones.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FrameClock {
    last_ns: Option<i64>,
    stale: u64,
}

impl FrameClock {
    /// A clock that has seen no timestamp.
    pub const fn new() -> Self {
        Self {
            last_ns: None,
            stale: 0,
        }
    }

    /// Accepts `t_ns` if it advances; otherwise counts it and returns [`Tick::Stale`] without changing state.
    pub fn tick(&mut self, t_ns: i64) -> Tick {
        match self.last_ns {
            None => {
                self.last_ns = Some(t_ns);
                Tick::First
            }
            Some(last) if t_ns > last => {
                self.last_ns = Some(t_ns);
                // The i64 difference is exact for any realistic pair; i128 only when it would overflow.
                let dt = t_ns
                    .checked_sub(last)
                    .map_or_else(|| (i128::from(t_ns) - i128::from(last)) as f64, |d| d as f64)
                    * 1e-9;
                Tick::Advance { dt }
            }
            Some(_) => {
                self.stale += 1;
                Tick::Stale
            }
        }
    }

    /// Forgets the last timestamp (the stale counter is kept).
    pub fn reset(&mut self) {
        self.last_ns = None;
    }

    /// Last accepted timestamp.
    pub const fn last_ns(&self) -> Option<i64> {
        self.last_ns
    }

    /// Number of stale (repeated or backward) timestamps seen so far.
    pub const fn stale(&self) -> u64 {
        self.stale
    }
}

/// How a causal filter treats missing (`NaN`) input.
///
/// Up to `max_gap` consecutive missing samples are bridged: the filter holds or extrapolates and flags the output
/// [`Provenance::Predicted`]. From the `max_gap + 1`-th missing sample on, the output is `NaN` flagged
/// [`Provenance::Missing`], and the filter restarts from the next measurement as if freshly reset.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GapPolicy {
    /// Longest run of missing samples that is bridged, in frames. `0` outputs `NaN` for every missing sample.
    pub max_gap: u32,
}

impl GapPolicy {
    /// Default bridge length: 10 frames (0.1 s at 100 Hz).
    pub const DEFAULT: Self = Self { max_gap: 10 };

    /// A policy bridging up to `max_gap` frames.
    pub const fn new(max_gap: u32) -> Self {
        Self { max_gap }
    }
}

impl Default for GapPolicy {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Counts the current run of missing samples against a [`GapPolicy`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct GapState {
    run: u32,
}

impl GapState {
    /// No missing run in progress.
    pub const fn new() -> Self {
        Self { run: 0 }
    }

    /// Records one missing sample. Returns `true` if it is to be bridged (predicted), `false` once the run is
    /// longer than `policy.max_gap` (output `NaN`, filter state to be reset).
    pub fn missing(&mut self, policy: GapPolicy) -> bool {
        self.run = self.run.saturating_add(1);
        self.run <= policy.max_gap
    }

    /// Records a measured sample, ending any missing run.
    pub fn measured(&mut self) {
        self.run = 0;
    }

    /// Length of the current missing run.
    pub const fn run(&self) -> u32 {
        self.run
    }
}

/// One output point: three coordinates and one flag for all of them. Coordinates are `NaN` exactly when `flag`
/// is [`Provenance::Missing`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointSample {
    /// Output coordinates.
    pub xyz: [f64; 3],
    /// Where they came from.
    pub flag: Provenance,
}

impl PointSample {
    /// A missing output point.
    pub const MISSING: Self = Self {
        xyz: [f64::NAN; 3],
        flag: Provenance::Missing,
    };
}

/// A causal filter of one 3D point (the three axes filtered jointly, e.g. a Kalman filter).
///
/// A measurement with any `NaN` coordinate is missing. `confidence` in `(0, 1]` scales the measurement trust
/// (pass `1.0` when the source has none); filters that do not use it ignore it.
pub trait PointFilter {
    /// Feeds one point measured at `t_ns` and returns the filtered point.
    fn step(&mut self, t_ns: i64, xyz: [f64; 3], confidence: f64) -> PointSample;

    /// Clears the state. Parameters and counters are kept.
    fn reset(&mut self);

    /// How many measurements were ignored because their timestamp did not advance.
    fn stale_timestamps(&self) -> u64;
}
