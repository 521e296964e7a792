//! End-to-end tests that start the pipeline as real processes (`tests/`); they run the
//! `myoflow` and stage binaries of the same build.
