//! The shared stage loop: iceoryx2 node, services, wake-ups, clocks, heartbeat (built by the stages issue).
