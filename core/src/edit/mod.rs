//! Light editing in the gradient domain of β (the paper's light editing).
//!
//! Per edit, for one fixture: take `g = ∇β`, transform it (`scale`, `rotate`, `translate`,
//! `diffuse`, `sharpen`), blend the transformed field in where the (feathered) mask and the
//! strength say, `g' = g + strength·mask·(T(g) − g)`, and reconstruct `β'` from `∇²β' = div(g')`
//! with Neumann boundaries ([`poisson`]). `paint` sets or multiplies β directly.
//!
//! Where the result sits: without a mask the fixture's mean share is kept. With a mask, the
//! result is blended in by the feathered mask, `β + m·(β' − β)`, with `β'` shifted so that it
//! meets `β` across the feather band: beyond the feather nothing changes at all.
//!
//! Then the shares are restored: the edited fixture is clamped to [0, 1] and the other
//! fixtures are scaled in proportion so that `Σ β_i = 1` (shared equally where they were all 0).

mod blur;
mod dct;
pub mod ops;
pub mod poisson;
mod spec;

pub use ops::{apply, forget_unedited, restore_shares, Edit, Operation};
pub use spec::{import_beta, load_edit_list, parse_edit_list, parse_op, resolve, resolve_with, EditSpec, EDIT_SCHEMA};
