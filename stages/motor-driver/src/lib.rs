//! Motor driver stage: Eq. 2 at 1 kHz, tension limits, watchdog, hardware backends (built by the stages issue).
