//! Floats as heap keys, ordered by `total_cmp`: a NaN cannot break a heap's invariant, and
//! the path search (f32 costs) and the simulation's event queue (f64 times) share one rule.

use std::cmp::Ordering;

/// A float ordered (and compared for equality) by `total_cmp`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct TotalOrd<F>(pub F);

pub(crate) trait TotalCmp: Copy {
    fn total_cmp_to(&self, other: &Self) -> Ordering;
}

impl TotalCmp for f32 {
    fn total_cmp_to(&self, other: &Self) -> Ordering {
        self.total_cmp(other)
    }
}

impl TotalCmp for f64 {
    fn total_cmp_to(&self, other: &Self) -> Ordering {
        self.total_cmp(other)
    }
}

impl<F: TotalCmp> PartialEq for TotalOrd<F> {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}

impl<F: TotalCmp> Eq for TotalOrd<F> {}

impl<F: TotalCmp> PartialOrd for TotalOrd<F> {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl<F: TotalCmp> Ord for TotalOrd<F> {
    fn cmp(&self, other: &Self) -> Ordering {
        self.0.total_cmp_to(&other.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;

    #[test]
    fn a_min_heap_pops_the_smallest_first_whatever_nans_it_holds() {
        let mut heap = BinaryHeap::new();
        for (i, c) in [3.0f32, f32::NAN, -1.0, 2.0, 0.0, -0.0]
            .into_iter()
            .enumerate()
        {
            heap.push(Reverse((TotalOrd(c), i as u32)));
        }
        let order: Vec<u32> = std::iter::from_fn(|| heap.pop().map(|Reverse((_, i))| i)).collect();
        // -1, -0, 0, 2, 3, then the (positive) NaN last.
        assert_eq!(order, vec![2, 5, 4, 3, 0, 1]);
    }
}
