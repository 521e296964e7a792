//! Converter stage: plays the motion, joint refs -> muscle refs with corrections at 1 kHz (built by the stages issue).
