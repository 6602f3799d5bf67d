//! Activation memory planned by liveness, with no GPU: which slot holds each root.
//!
//! A root is live from the first op that touches it to the last (inputs from the start,
//! outputs to the end). Inputs get buffers of their own (the host writes them before a run);
//! every other root takes a free slot when it becomes live, best fit first (else the largest
//! free slot, grown), and gives it back after its last reader has run.
use crate::error::{Error, Result};
use crate::graph::Graph;

/// Where a root lives.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Place {
    /// Slot `k` of the plan (an arena slot at compile).
    Slot(usize),
    /// Input buffer `k` (in the order of the graph's inputs).
    Input(usize),
    /// No op touches it.
    Unused,
}

/// The memory plan of a graph: slot sizes, input buffers and where every root lives.
#[derive(Clone, Debug)]
pub struct MemoryPlan {
    /// Bytes of each slot.
    pub slots: Vec<u64>,
    /// Bytes of each input buffer.
    pub inputs: Vec<u64>,
    /// Place of every root.
    pub roots: Vec<Place>,
    /// Bytes of the largest set of roots alive at once.
    pub peak_live_bytes: u64,
    /// Bytes of the largest root that is used.
    pub largest_root_bytes: u64,
}

impl MemoryPlan {
    /// Plan `graph`'s roots by liveness over its ops, in order.
    pub fn build(graph: &Graph) -> MemoryPlan {
        let nops = graph.nodes.len();
        let nroots = graph.roots.len();
        let root_of = |t: &crate::ir::TensorId| graph.tensors[t.0].root;
        let mut first = vec![usize::MAX; nroots];
        let mut last = vec![0usize; nroots];
        for (i, op) in graph.nodes.iter().enumerate() {
            for t in op.reads().iter().chain(&op.writes()) {
                let r = root_of(t);
                first[r] = first[r].min(i);
                last[r] = last[r].max(i);
            }
        }
        for (_, t) in &graph.inputs {
            first[root_of(t)] = 0;
        }
        for (_, t) in &graph.outputs {
            let r = root_of(t);
            last[r] = nops;
            first[r] = first[r].min(nops);
        }
        let bytes = |r: usize| graph.roots[r].bytes();
        let mut roots = vec![Place::Unused; nroots];
        let mut inputs = vec![];
        for (_, t) in &graph.inputs {
            let r = root_of(t);
            if roots[r] == Place::Unused {
                roots[r] = Place::Input(inputs.len());
                inputs.push(bytes(r));
            }
        }
        let mut by_first: Vec<Vec<usize>> = vec![vec![]; nops + 1];
        let mut by_last: Vec<Vec<usize>> = vec![vec![]; nops + 1];
        let mut largest = 0;
        for r in 0..nroots {
            if first[r] != usize::MAX {
                by_first[first[r]].push(r);
                by_last[last[r]].push(r);
                largest = largest.max(bytes(r));
            }
        }
        let mut slots: Vec<u64> = vec![];
        let mut free: Vec<usize> = vec![];
        let (mut live, mut peak) = (0u64, 0u64);
        for i in 0..=nops {
            for &r in &by_first[i] {
                let need = bytes(r);
                live += need;
                if matches!(roots[r], Place::Input(_)) {
                    continue;
                }
                let fit = free
                    .iter()
                    .enumerate()
                    .filter(|(_, &s)| slots[s] >= need)
                    .min_by_key(|(_, &s)| slots[s])
                    .map(|(k, _)| k)
                    .or_else(|| free.iter().enumerate().max_by_key(|(_, &s)| slots[s]).map(|(k, _)| k));
                let slot = match fit {
                    Some(k) => free.swap_remove(k),
                    None => {
                        slots.push(0);
                        slots.len() - 1
                    }
                };
                slots[slot] = slots[slot].max(need);
                roots[r] = Place::Slot(slot);
            }
            peak = peak.max(live);
            for &r in &by_last[i] {
                live -= bytes(r);
                if let Place::Slot(s) = roots[r] {
                    free.push(s);
                }
            }
        }
        MemoryPlan {
            slots,
            inputs,
            roots,
            peak_live_bytes: peak,
            largest_root_bytes: largest,
        }
    }

    /// An error when a root exceeds the largest buffer binding the adapter allows.
    pub fn check_limit(&self, limit: u64) -> Result<()> {
        if self.largest_root_bytes > limit {
            return Err(Error::LimitExceeded { bytes: self.largest_root_bytes, limit });
        }
        Ok(())
    }

    /// Bytes of the slots (rounded as buffers are) plus the inputs.
    pub fn bytes(&self) -> u64 {
        self.slots.iter().chain(&self.inputs).map(|s| s.max(&16).div_ceil(16) * 16).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layers::Act;
    use crate::options::ConvVariant;
    use crate::Shape;

    fn chain(len: usize) -> Graph {
        let mut g = Graph::new(ConvVariant::Direct);
        let mut x = g.input("x", Shape::new(1, 4, 8, 8));
        for i in 0..len {
            x = g.activation(&format!("a{i}"), x, Act::Relu);
        }
        g.output("y", x);
        g
    }

    #[test]
    fn a_chain_needs_two_slots_whatever_its_length() {
        for len in [2, 3, 10] {
            let p = MemoryPlan::build(&chain(len));
            // 4 x 8 x 8 f32 = 1 KiB per tensor.
            assert_eq!(p.slots, vec![1024, 1024], "chain of {len}");
            assert_eq!(p.inputs, vec![1024]);
            // An op's input and its output; the graph input dies after the first op.
            assert_eq!(p.peak_live_bytes, 2 * 1024);
        }
    }

    #[test]
    fn a_tensor_read_later_keeps_its_slot_until_then() {
        let mut g = Graph::new(ConvVariant::Direct);
        let x = g.input("x", Shape::new(1, 1, 4, 4));
        let a = g.activation("a", x, Act::Relu);
        let b = g.activation("b", a, Act::Relu);
        let c = g.activation("c", b, Act::Relu);
        let d = g.add("d", c, a, Act::Identity).unwrap();
        g.output("d", d);
        let p = MemoryPlan::build(&g);
        let place = |t: crate::TensorId| p.roots[g.tensors[t.0].root];
        // a lives until d, so b, c and d never share its slot; b is dead when d is written.
        for t in [b, c, d] {
            assert_ne!(place(a), place(t));
        }
        assert_ne!(place(b), place(c));
        assert_eq!(place(d), place(b));
        assert_eq!(place(x), Place::Input(0));
        assert_eq!(p.slots.len(), 3);
    }

    #[test]
    fn a_big_tensor_grows_a_free_slot_instead_of_adding_one() {
        let mut g = Graph::new(ConvVariant::Direct);
        let x = g.input("x", Shape::new(1, 1, 4, 4));
        let a = g.activation("a", x, Act::Relu);
        let b = g.activation("b", a, Act::Relu);
        let big = g.upsample("up", b, 4, None).unwrap();
        g.output("y", big);
        let p = MemoryPlan::build(&g);
        assert_eq!(p.slots.len(), 2);
        assert!(p.slots.contains(&(64 * 16)), "{:?}", p.slots);
        assert_eq!(p.largest_root_bytes, 64 * 16);
        assert!(p.check_limit(1024).is_ok());
        assert!(matches!(p.check_limit(1023), Err(Error::LimitExceeded { bytes: 1024, limit: 1023 })));
    }

    #[test]
    fn unused_roots_take_no_memory() {
        let mut g = chain(2);
        g.alloc(1, 1000, 100, 100);
        let p = MemoryPlan::build(&g);
        assert_eq!(*p.roots.last().unwrap(), Place::Unused);
        assert_eq!(p.largest_root_bytes, 1024);
    }
}
