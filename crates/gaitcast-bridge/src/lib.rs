//! gaitcast-bridge.
