//! The global scheduler's policies: which waiting job goes to which idle vehicle.

/// Which waiting job goes to which idle vehicle.
pub trait Policy {
    /// `jobs` are in arrival order; `idle` lists idle vehicles; `cost(v, j)` is the estimated
    /// (empty travel, completion) time for vehicle v doing job j, `None` when it may not.
    fn choose(
        &mut self,
        jobs: &[usize],
        idle: &[usize],
        cost: &mut dyn FnMut(usize, usize) -> Option<(f64, f64)>,
    ) -> Option<(usize, usize)>;
}

/// The oldest job goes to the idle vehicle that reaches its pick-up soonest (default).
pub struct NearestIdle;
/// Among all waiting jobs and idle vehicles, the pair that finishes first.
pub struct EarliestCompletion;
/// The oldest job goes to the first idle vehicle allowed to serve it.
pub struct Fifo;

impl Policy for NearestIdle {
    fn choose(
        &mut self,
        jobs: &[usize],
        idle: &[usize],
        cost: &mut dyn FnMut(usize, usize) -> Option<(f64, f64)>,
    ) -> Option<(usize, usize)> {
        for &j in jobs {
            let best = idle
                .iter()
                .filter_map(|&v| cost(v, j).map(|c| (c.0, v)))
                .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            if let Some((_, v)) = best {
                return Some((j, v));
            }
        }
        None
    }
}

impl Policy for EarliestCompletion {
    fn choose(
        &mut self,
        jobs: &[usize],
        idle: &[usize],
        cost: &mut dyn FnMut(usize, usize) -> Option<(f64, f64)>,
    ) -> Option<(usize, usize)> {
        let mut best: Option<(f64, usize, usize)> = None;
        for &j in jobs {
            for &v in idle {
                if let Some((_, done)) = cost(v, j)
                    && best.is_none_or(|b| done < b.0)
                {
                    best = Some((done, j, v));
                }
            }
        }
        best.map(|b| (b.1, b.2))
    }
}

impl Policy for Fifo {
    fn choose(
        &mut self,
        jobs: &[usize],
        idle: &[usize],
        cost: &mut dyn FnMut(usize, usize) -> Option<(f64, f64)>,
    ) -> Option<(usize, usize)> {
        for &j in jobs {
            if let Some(&v) = idle.iter().find(|&&v| cost(v, j).is_some()) {
                return Some((j, v));
            }
        }
        None
    }
}
