//! Where a variable sits: in the basis, or non-basic at a bound.

/// The bound state of a variable (structural or artificial).
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(super) enum BoundState {
    /// In the basis: its value is x_B = B^-1 (b - N x_N).
    Basic,
    /// Non-basic at its lower bound.
    #[default]
    AtLower,
    /// Non-basic at its upper bound.
    AtUpper,
    /// Non-basic free variable held at zero.
    AtZero,
}

impl BoundState {
    /// The sign of the move that takes a non-basic variable into the interior (+1 up
    /// from its lower bound, -1 down from its upper; 0 for basic and free variables).
    #[inline(always)]
    pub(super) fn toward(self) -> f64 {
        match self {
            BoundState::AtLower => 1.0,
            BoundState::AtUpper => -1.0,
            BoundState::Basic | BoundState::AtZero => 0.0,
        }
    }
}
