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

/// A float and an id packed into one integer that orders as (`total_cmp`, id): the path
/// searches' heaps compare one `u64` instead of a float and an id.
#[inline]
pub(crate) fn packed_key(x: f32, id: u32) -> u64 {
    let b = x.to_bits();
    // Negative floats order backwards by their bits: flip them all; flip the sign bit of
    // the others so they come after.
    let k = if b >> 31 == 1 { !b } else { b | 0x8000_0000 };
    ((k as u64) << 32) | id as u64
}

/// The id of a [`packed_key`].
#[inline]
pub(crate) fn packed_id(key: u64) -> u32 {
    key as u32
}

/// The float of a [`packed_key`].
#[inline]
pub(crate) fn packed_value(key: u64) -> f32 {
    let k = (key >> 32) as u32;
    f32::from_bits(if k >> 31 == 1 { k & 0x7fff_ffff } else { !k })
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

    proptest::proptest! {
        #[test]
        fn packed_keys_order_as_total_cmp_then_id(a: f32, b: f32, i: u32, j: u32) {
            let by_key = packed_key(a, i).cmp(&packed_key(b, j));
            let by_pair = (TotalOrd(a), i).cmp(&(TotalOrd(b), j));
            proptest::prop_assert_eq!(by_key, by_pair);
            proptest::prop_assert_eq!(packed_value(packed_key(a, i)).to_bits(), a.to_bits());
            proptest::prop_assert_eq!(packed_id(packed_key(a, i)), i);
        }
    }
}
