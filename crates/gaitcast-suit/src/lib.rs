//! gaitcast-suit.
