//! gaitcast-runner.
