//! What a frame's parts cost, measured with a clock the shell hands in: the core reads no
//! time itself (lockstep runs and tests give none, and then every cost is 0), so its output
//! never depends on how long it took.

/// A source of monotonic time in ns, or none.
#[derive(Debug, Clone, Copy, Default)]
pub struct Clock(Option<fn() -> u64>);

impl Clock {
    /// Times with `now_ns` (e.g. the runtime's `monotonic_ns`).
    pub fn new(now_ns: fn() -> u64) -> Self {
        Self(Some(now_ns))
    }

    /// No clock: every cost reads 0.
    pub const NONE: Self = Self(None);

    /// The time, ns; 0 without a clock.
    pub fn now_ns(&self) -> u64 {
        self.0.map_or(0, |f| f())
    }
}

/// Time spent per part of the last frame, ns (all 0 unless the triangulator has a clock:
/// [`crate::Triangulator::set_clock`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PartCosts {
    /// Marker search in both images: grey conversion, downscaling, ArUco candidates and
    /// decoding, excluding the refinement below, ns.
    pub detection_ns: u64,
    /// Sub-pixel corner refinement and the motion-blur gauge of the chosen marker, ns.
    pub refinement_ns: u64,
    /// Undistorting the points, epipolar checks, DLT, the marker pose fit and its
    /// refinement, the cork's triangulation, ns.
    pub triangulation_ns: u64,
    /// The cork search in both images (colour threshold and centroid), ns.
    pub cork_ns: u64,
}

impl PartCosts {
    /// The parts' names as the stage summary and the bench print them, in field order.
    pub const NAMES: [&'static str; 4] = ["detection", "refinement", "triangulation", "cork"];

    /// The parts in [`PartCosts::NAMES`] order, ns.
    pub fn as_array(&self) -> [u64; 4] {
        [
            self.detection_ns,
            self.refinement_ns,
            self.triangulation_ns,
            self.cork_ns,
        ]
    }
}
