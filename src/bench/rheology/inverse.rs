//! A material from targets (filled in below).
