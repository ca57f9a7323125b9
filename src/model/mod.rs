//! Pure vehicle physics.
