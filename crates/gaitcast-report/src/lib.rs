//! gaitcast-report.
