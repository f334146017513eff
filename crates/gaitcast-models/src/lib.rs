//! gaitcast-models: placeholder; its issue fills it.
