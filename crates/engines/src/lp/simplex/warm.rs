//! Re-solves in a sweep where only b moves (`resolve_b`): the no-pivot path on the
//! slot's or a seed's basis, then the dual simplex from the cached reduced costs.

use super::Simplex;
use super::bound_state::BoundState::Basic;
use super::core::{Core, End};
use super::kernels::same_bits;
use super::settings::{LONG_STEP_COLUMNS, MAX_SLOTS, REFACTOR_EVERY};
use super::slots::{SlotState, store_basis_cache, swap_cached};
use crate::lp::{BoxLp, LpError, LpStatus};

impl Simplex {
    /// `LpSolver::resolve_b` (see there for the caller's promise). Tries, without
    /// comparing the LP data, the no-pivot path on `slot`'s own basis, then on each
    /// seed's in turn (adopting the first that fits); otherwise the warm dual simplex
    /// from the basis among these that leaves the fewest basic variables out of
    /// bounds (the slot's own on a tie; a seed's is copied into the slot; with no
    /// basis of its own, the slot takes the first usable seed's). A slot with no
    /// basis and no usable seed starts the full `solve` from the sibling's basis
    /// (copied in, or narrowed to A's columns from a wider LP's: `narrow_slot`;
    /// the solve prices it for this cost, so from the sibling's point,
    /// feasible when b is the same, the primal simplex usually needs a few pivots
    /// where a cold start needs about m). So does a wide LP (n >=
    /// `LONG_STEP_COLUMNS`) whose best basis leaves at least m basic variables out
    /// of bounds (b moved far, as between distant directions), when the costed
    /// columns are non-basic in the sibling's basis (its duals for this cost are
    /// then 0, so at most those columns need a flip). Otherwise the full `solve`
    /// runs, from whatever basis the slot holds.
    pub fn resolve_b(
        &mut self,
        slot: usize,
        seeds: &[usize],
        sibling: Option<usize>,
        lp: &BoxLp<'_>,
        x_out: &mut [f64],
    ) -> Result<LpStatus, LpError> {
        let (m, n) = lp.a.shape();
        let mut try_fast = true;
        // A narrow LP of another shape than the last one solved (the first bound
        // LP after a max-force LP) goes straight to the full solve: measured on the
        // 31-muscle sweep, that takes 7 % fewer instructions than these paths. A
        // wide one takes them, for the sibling's narrowed basis when its own is far.
        let shaped = n == self.n || n >= LONG_STEP_COLUMNS;
        if shaped && x_out.len() == n && lp.check().is_ok() {
            self.set_shape(m, n);
            debug_assert!(
                !self.reusable(slot) || self.same_data(slot, lp),
                "resolve_b: slot {slot} was last solved with other A, cost or bounds"
            );
            let mut fewest = match self.rhs_only_path(slot, lp, x_out) {
                Ok(st) => {
                    self.stats.solves += 1;
                    self.stats.no_pivot += 1;
                    return Ok(st);
                }
                Err(out) => out,
            };
            // The basis to start the dual simplex from: the slot's own unless a
            // seed's leaves fewer basic variables out of bounds (or the slot has
            // none: then the first usable seed's).
            let mut start = None;
            for &from in seeds {
                if from == slot || from >= MAX_SLOTS || slot >= MAX_SLOTS || !self.reusable(from) {
                    continue;
                }
                debug_assert!(self.same_data(from, lp), "resolve_b: seed {from} differs");
                match self.rhs_only_path(from, lp, x_out) {
                    Ok(st) => {
                        self.copy_slot(from, slot);
                        self.stats.solves += 1;
                        self.stats.no_pivot += 1;
                        self.stats.seeded += 1;
                        return Ok(st);
                    }
                    Err(out)
                        if out < fewest
                            || start.is_none()
                                && !self.slots.get(slot).is_some_and(|s| s.valid) =>
                    {
                        (fewest, start) = (out, Some(from));
                    }
                    Err(_) => {}
                }
            }
            let far = n >= LONG_STEP_COLUMNS && fewest != u32::MAX && fewest as usize >= m;
            if let Some(from) = start {
                self.copy_slot(from, slot);
            } else if let Some(from) = sibling
                && from != slot
                && from < MAX_SLOTS
                && slot < MAX_SLOTS
                && self.reusable(from)
                && self.slots[from].status.len() >= n + m
                && (!self.slots.get(slot).is_some_and(|s| s.valid)
                    || far && self.costs_nonbasic(from, lp.cost))
            {
                // The sibling's cache (reduced costs, no-pivot data) is for its own
                // cost: only its basis is taken.
                if self.slots[from].status.len() == n + m {
                    self.copy_slot(from, slot);
                } else {
                    self.narrow_slot(from, slot, n);
                }
                self.slots[slot].cache_ok = false;
                return self.solve_inner(slot, false, lp, x_out);
            }
            // The no-pivot path has failed on `slot`'s basis (its own, or a seed's
            // just copied), if it holds one: the dual simplex starts from there.
            if let Some(result) = self.warm_dual(slot, lp, x_out) {
                return Ok(result);
            }
            try_fast = !self.reusable(slot);
        }
        self.solve_inner(slot, try_fast, lp, x_out)
    }

    /// The b-only re-solve when `slot`'s own basis (a certified optimum for the same
    /// A, cost and bounds, as `resolve_b`'s caller promises) put x_B = B^-1 (b - nx)
    /// out of bounds: the basis is still dual feasible with the cached reduced costs
    /// (d = c - A^T B^-T c_B does not involve b), so the dual simplex starts at once,
    /// without `solve_inner`'s data checks and from-scratch evaluation. The result is
    /// certified like every other. None (the full solve must run) if the slot's
    /// matrix is no longer cached, or if the dual simplex fails or finds the LP
    /// infeasible: the full solve then rechecks from a fresh evaluation.
    pub(super) fn warm_dual(
        &mut self,
        slot: usize,
        lp: &BoxLp<'_>,
        x_out: &mut [f64],
    ) -> Option<LpStatus> {
        let (m, n) = (self.m, self.n);
        if !self.reusable(slot) {
            return None;
        }
        let s = &mut self.slots[slot];
        let e = self
            .a_cache
            .entries
            .iter()
            .find(|e| e.generation == s.generation && e.m == m && e.n == n)?;
        let w = &mut self.w;
        w.lo[..n].copy_from_slice(lp.lower);
        w.up[..n].copy_from_slice(lp.upper);
        w.cost[..n].copy_from_slice(lp.cost);
        for v in [&mut w.lo, &mut w.up, &mut w.cost] {
            v[n..].fill(0.0);
        }
        // Non-basic x at their bounds (artificials at 0) with the slot's products
        // (N x_N and its absolute sums) and reduced costs, then x_B = B^-1 (b - nx).
        // The cached arrays are swapped into the work arrays, not copied: the
        // slot's cache is stored anew if the dual simplex succeeds, and is invalid
        // otherwise.
        w.x[..n].copy_from_slice(&s.x_nb);
        w.x[n..].fill(0.0);
        swap_cached(&mut w.xn, &mut s.x_nb);
        swap_cached(&mut w.nx, &mut s.nx);
        swap_cached(&mut w.nabs, &mut s.nabs);
        swap_cached(&mut w.d, &mut s.d);
        s.cache_ok = false;
        for ((r, b), nx) in w.rhs.iter_mut().zip(lp.b).zip(&w.nx) {
            *r = b - nx;
        }
        for i in 0..m {
            let row = &s.binv[i * m..(i + 1) * m];
            w.x[s.basis[i]] = row.iter().zip(&w.rhs).map(|(p, r)| p * r).sum();
        }
        // rhs, the products and x_B are those of the slot's basis (the dual
        // simplex keeps them up to date: `Core::exchange_products`).
        let dtol = s.dtol;
        let mut core = Core::new(lp, (&e.a, &e.at), s, w, dtol, true);
        let end = core.dual();
        let result = match end {
            Ok(End::Optimal) => core.certify(x_out).ok(),
            _ => None,
        };
        let (pivots, cleanup, refactors, dtol) =
            (core.pivots, core.cleanup_pivots, core.refactors, core.dtol);
        let s = &mut self.slots[slot];
        s.cache_ok = result.is_some();
        // After an error or a failed check B^-1 may be unusable (a failed
        // refactorisation): the full solve then starts cold.
        s.valid &= result.is_some() || matches!(end, Ok(End::Infeasible));
        let objective = result?;
        store_basis_cache(s, lp, &mut self.w, dtol);
        self.count(pivots, cleanup, refactors);
        self.stats.warm_dual += 1;
        Some(LpStatus::Optimal { objective })
    }

    /// Whether every column with a cost is non-basic in `slot`'s basis (its
    /// duals for this cost are then 0, and its basis dual feasible for it up to
    /// the costed columns' own bounds).
    fn costs_nonbasic(&self, slot: usize, cost: &[f64]) -> bool {
        let s = &self.slots[slot];
        s.basis
            .iter()
            .all(|&j| cost.get(j).is_none_or(|&c| c == 0.0))
    }

    /// Slot `from`'s basis into `slot` for an LP on the first `n` of its columns
    /// (a max-force LP's [A | -tau] for a bound LP on A): the kept columns' and
    /// the artificials' bound states carry over, and a dropped basic column's row
    /// goes to the non-basic artificial that B^-1 weighs most in that row (the
    /// basis stays non-singular when that weight is not 0). B^-1 is not copied:
    /// the solve refactors it (`updates` at its limit; a singular basis starts
    /// cold).
    fn narrow_slot(&mut self, from: usize, slot: usize, n: usize) {
        let m = self.m;
        if self.slots.len() <= slot {
            self.slots.resize_with(slot + 1, SlotState::default);
        }
        let src = std::mem::take(&mut self.slots[from]);
        let wide = src.status.len() - m;
        let dst = &mut self.slots[slot];
        dst.shape(m, n);
        dst.status[..n].copy_from_slice(&src.status[..n]);
        dst.status[n..].copy_from_slice(&src.status[wide..]);
        dst.art_sign.copy_from_slice(&src.art_sign);
        for r in 0..m {
            let j = src.basis[r];
            dst.basis[r] = if j < n {
                j
            } else if j >= wide {
                n + (j - wide)
            } else {
                let row = &src.binv[r * m..(r + 1) * m];
                let k = (0..m)
                    .filter(|&k| dst.status[n + k] != Basic)
                    .max_by(|&x, &y| row[x].abs().total_cmp(&row[y].abs()))
                    .unwrap_or(0);
                dst.status[n + k] = Basic;
                n + k
            };
        }
        dst.generation = src.generation;
        dst.updates = REFACTOR_EVERY;
        dst.valid = true;
        dst.cache_ok = false;
        self.slots[from] = src;
    }

    /// Copies slot `from`'s state into `slot`.
    fn copy_slot(&mut self, from: usize, slot: usize) {
        if self.slots.len() <= slot {
            self.slots.resize_with(slot + 1, SlotState::default);
        }
        let (src, dst) = if from < slot {
            let (a, b) = self.slots.split_at_mut(slot);
            (&a[from], &mut b[0])
        } else {
            let (a, b) = self.slots.split_at_mut(from);
            (&b[0], &mut a[slot])
        };
        dst.clone_from(src);
    }

    /// Whether `slot`'s cached LP data (A generation, cost, bounds) is bitwise `lp`'s.
    pub(super) fn same_data(&self, slot: usize, lp: &BoxLp<'_>) -> bool {
        let s = &self.slots[slot];
        self.a_cache
            .entries
            .iter()
            .any(|e| e.generation == s.generation && same_bits(&e.a, lp.a.as_slice()))
            && same_bits(&s.c_cost, lp.cost)
            && same_bits(&s.c_lo, lp.lower)
            && same_bits(&s.c_up, lp.upper)
    }
}
