//! Rooms for plans that come without them.
