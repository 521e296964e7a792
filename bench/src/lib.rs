//! Latency benchmarks: transport ping-pong, pipeline end-to-end and per hop, micro benches (built by the benchmarks issue).
