//! gaitcast-spec: placeholder; its issue fills it.
