//! Fake-hardware stage: steps the plant and world at 1 kHz over iceoryx2 (built by the stages issue).
