//! End-to-end tests that start the pipeline as real processes (filled by the stages and supervisor issues).
