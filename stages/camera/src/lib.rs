//! Camera stage: fake, v4l2 and file sources writing stereo frames into loaned iceoryx2 samples (built by the stages issue).
