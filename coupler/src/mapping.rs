//! Mapping between the interface exchange nodes of two processes. Today: conforming
//! meshes, matched node by node by position (the mesher builds the fluid's lumen and the
//! solid's wall on the same surface nodes), with a check that the map is one to one.
//! Nodal forces are conservative under it (each force goes to exactly one node) and
//! nodal values are moved unchanged.

use fem::Error;
use std::collections::HashMap;

/// For each exchange node of the source, the index of the target's node at the same
/// place.
#[derive(Clone, Debug, PartialEq)]
pub struct NodeMap {
    pub to: Vec<usize>,
}

impl NodeMap {
    /// Match `source` and `target` coordinates (x y z per node) within 1e-8 of the
    /// largest coordinate. Errors: different counts, a source node with no target node
    /// there, two nodes of one side at the same place (the map would not be one to one).
    pub fn conforming(
        source: &[f64],
        target: &[f64],
        names: (&str, &str),
    ) -> Result<NodeMap, Error> {
        let (a, b) = names;
        if source.len() != target.len() {
            return Err(Error::new(format!(
                "the interface does not conform: the {a} has {} interface nodes, the {b} {}",
                source.len() / 3,
                target.len() / 3
            )));
        }
        let scale = source
            .iter()
            .chain(target)
            .fold(0.0f64, |m, v| m.max(v.abs()))
            .max(1e-300);
        let tol = 1e-8 * scale;
        let key = |c: &[f64]| [0, 1, 2].map(|k| (c[k] / tol).round() as i64);
        let mut index: HashMap<[i64; 3], usize> = HashMap::new();
        for (j, c) in target.chunks(3).enumerate() {
            if let Some(k) = index.insert(key(c), j) {
                return Err(Error::new(format!(
                    "the {b}'s interface nodes {k} and {j} lie at the same place {c:?}: a node map to it would not be one to one"
                )));
            }
        }
        let mut taken = vec![usize::MAX; target.len() / 3];
        let mut to = Vec::with_capacity(source.len() / 3);
        for (i, c) in source.chunks(3).enumerate() {
            let j = *index.get(&key(c)).ok_or_else(|| {
                Error::new(format!(
                    "the interface does not conform: the {a} node at {c:?} has no {b} node there"
                ))
            })?;
            if taken[j] != usize::MAX {
                return Err(Error::new(format!(
                    "the {a}'s interface nodes {} and {i} both map to the {b}'s node {j} at {c:?}: not one to one",
                    taken[j]
                )));
            }
            taken[j] = i;
            to.push(j);
        }
        Ok(NodeMap { to })
    }

    /// Move `values` (`ncomp` per source node) to the target's node order.
    pub fn forward(&self, values: &[f64], ncomp: usize) -> Vec<f64> {
        let mut out = vec![0.0; values.len()];
        for (i, &j) in self.to.iter().enumerate() {
            out[j * ncomp..(j + 1) * ncomp].copy_from_slice(&values[i * ncomp..(i + 1) * ncomp]);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conforming_nodes_match_and_bad_interfaces_are_named() {
        let a = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0];
        let b = [0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1e-12];
        let m = NodeMap::conforming(&a, &b, ("fluid", "solid")).unwrap();
        assert_eq!(m.to, vec![1, 2, 0]);
        assert_eq!(m.forward(&[1.0, 2.0, 3.0], 1), vec![3.0, 1.0, 2.0]);
        let e = NodeMap::conforming(&a, &b[..6], ("fluid", "solid")).unwrap_err();
        assert!(
            e.0.contains("does not conform") && e.0.contains("3 interface nodes"),
            "{e}"
        );
        let far = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.5];
        let e = NodeMap::conforming(&a, &far, ("fluid", "solid")).unwrap_err();
        assert!(e.0.contains("has no solid node there"), "{e}");
        let twice = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0];
        let e = NodeMap::conforming(&a, &twice, ("fluid", "solid")).unwrap_err();
        assert!(e.0.contains("not be one to one"), "{e}");
        let e = NodeMap::conforming(&twice, &a, ("fluid", "solid")).unwrap_err();
        assert!(e.0.contains("not one to one"), "{e}");
    }
}
