//! gaitcast-registry: placeholder; its issue fills it.
