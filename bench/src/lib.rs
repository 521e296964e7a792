//! Latency benchmarks of the myoflow pipeline's transports.
//!
//! * [`transport`]: one hop as a ping-pong between two processes (or two threads), over raw
//!   iceoryx2, the stage runtime over iceoryx2, a Unix domain socket and a crossbeam channel,
//!   each payload size side by side in one run, recorded in hdrhistogram.
//! * [`report`]: what a person reads (a terminal table, the ratios the project's targets are
//!   stated in) and what a machine reads (JSON), plus the `.hgrm` percentile files.
//! * [`plot`]: SVG latency percentile curves.
//! * [`pipeline`]: the real multi-process pipeline (`myoflow run`), per-hop and end-to-end
//!   latency, processing, the 1 kHz loop's jitter and deadline misses, from the stages'
//!   own summaries.
//!
//! The criterion micro benchmarks of the hot math live in `benches/hot_math.rs`.

pub mod error;
pub mod hgrm;
pub mod pipeline;
pub mod plot;
pub mod report;
pub mod transport;

pub use error::Error;
