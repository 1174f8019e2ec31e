//! Degrees of freedom of the mixed velocity–pressure spaces (eq. 63–64).
//!
//! Velocity nodes are the mesh's quadratic geometry nodes, plus for P2+ elements the face
//! nodes of tetrahedra (shared by the two cells of a face: the face bubble is continuous)
//! and the cell-centroid bubble nodes (local to the cell). Each velocity node carries
//! `dim` components; the global velocity DOF of node `n`, component `c` is `n * dim + c`
//! (node-blocked). After all velocity DOFs come the discontinuous pressure coefficients,
//! `dim + 1` per cell: DOF `nv * dim + cell * (dim + 1) + k`.
//!
//! Element-local order: velocity `i * dim + c` for local node `i`, then pressure `k`.

use crate::element::{CellShape, RefElement};
use crate::mesh::Mesh;
use std::collections::HashMap;

#[derive(Clone, Debug)]
pub struct DofMap {
    pub dim: usize,
    pub shape: CellShape,
    pub element: RefElement,
    pub geometry: RefElement,
    /// Velocity nodes per cell.
    pub nodes_per_cell: usize,
    /// Velocity-node indices of each cell (flat, `nodes_per_cell` each).
    pub cell_vnodes: Vec<usize>,
    /// Physical coordinates of each velocity node.
    pub vnode_coords: Vec<[f64; 3]>,
    /// The first `num_mesh_nodes` velocity nodes are the mesh nodes, in mesh order.
    pub num_mesh_nodes: usize,
    pub num_cells: usize,
}

impl DofMap {
    pub fn new(mesh: &Mesh) -> DofMap {
        let shape = mesh.shape;
        let dim = shape.dim();
        let element = RefElement::velocity(shape);
        let geometry = RefElement::geometry(shape);
        let ng = shape.num_nodes();
        let nv = element.len();
        let ncell = mesh.num_cells();
        let mut coords = mesh.nodes.clone();
        let mut cell_vnodes = Vec::with_capacity(ncell * nv);
        let mut faces: HashMap<[usize; 3], usize> = HashMap::new();
        let mut gv = vec![0.0; ng];
        let mut gg = vec![[0.0; 3]; ng];
        for c in 0..ncell {
            let cn = mesh.cell_nodes(c);
            cell_vnodes.extend_from_slice(cn);
            let map = |xi: [f64; 3], gv: &mut [f64], gg: &mut [[f64; 3]]| {
                geometry.eval(xi, gv, gg);
                let mut x = [0.0; 3];
                for (i, &n) in cn.iter().enumerate() {
                    for k in 0..3 {
                        x[k] += gv[i] * mesh.nodes[n][k];
                    }
                }
                x
            };
            for local in ng..nv {
                let is_face = shape == CellShape::Tet && local < 14;
                if is_face {
                    let f = local - 10;
                    let fv = shape.facet_vertices()[f];
                    let mut key = [cn[fv[0]], cn[fv[1]], cn[fv[2]]];
                    key.sort_unstable();
                    let id = *faces.entry(key).or_insert_with(|| {
                        coords.push(map(element.nodes[local], &mut gv, &mut gg));
                        coords.len() - 1
                    });
                    cell_vnodes.push(id);
                } else {
                    coords.push(map(element.nodes[local], &mut gv, &mut gg));
                    cell_vnodes.push(coords.len() - 1);
                }
            }
        }
        DofMap {
            dim,
            shape,
            element,
            geometry,
            nodes_per_cell: nv,
            cell_vnodes,
            vnode_coords: coords,
            num_mesh_nodes: mesh.nodes.len(),
            num_cells: ncell,
        }
    }

    pub fn num_vnodes(&self) -> usize {
        self.vnode_coords.len()
    }

    pub fn num_velocity_dofs(&self) -> usize {
        self.num_vnodes() * self.dim
    }

    pub fn pressure_per_cell(&self) -> usize {
        self.dim + 1
    }

    pub fn num_pressure_dofs(&self) -> usize {
        self.num_cells * self.pressure_per_cell()
    }

    pub fn num_dofs(&self) -> usize {
        self.num_velocity_dofs() + self.num_pressure_dofs()
    }

    pub fn dofs_per_cell(&self) -> usize {
        self.nodes_per_cell * self.dim + self.pressure_per_cell()
    }

    pub fn cell_vnodes(&self, c: usize) -> &[usize] {
        &self.cell_vnodes[c * self.nodes_per_cell..(c + 1) * self.nodes_per_cell]
    }

    pub fn velocity_dof(&self, node: usize, comp: usize) -> usize {
        node * self.dim + comp
    }

    pub fn pressure_dof(&self, cell: usize, k: usize) -> usize {
        self.num_velocity_dofs() + cell * self.pressure_per_cell() + k
    }

    /// Global DOFs of cell `c` in element-local order.
    pub fn cell_dofs(&self, c: usize, out: &mut Vec<usize>) {
        out.clear();
        for &n in self.cell_vnodes(c) {
            for k in 0..self.dim {
                out.push(n * self.dim + k);
            }
        }
        for k in 0..self.pressure_per_cell() {
            out.push(self.pressure_dof(c, k));
        }
    }
}

impl DofMap {
    /// Recompute the velocity-node coordinates after the mesh nodes moved (ALE); the
    /// numbering and the pattern stay.
    pub fn update_coords(&mut self, mesh: &Mesh) {
        let ng = self.shape.num_nodes();
        let nv = self.nodes_per_cell;
        let mut gv = vec![0.0; ng];
        let mut gg = vec![[0.0; 3]; ng];
        self.vnode_coords[..mesh.nodes.len()].copy_from_slice(&mesh.nodes);
        for c in 0..self.num_cells {
            let cn = mesh.cell_nodes(c);
            for local in ng..nv {
                self.geometry
                    .eval(self.element.nodes[local], &mut gv, &mut gg);
                let (x, _) = crate::fe::isoparametric(&gv, &gg, cn, &mesh.nodes, self.dim);
                let id = self.cell_vnodes[c * nv + local];
                self.vnode_coords[id] = x;
            }
        }
    }

    /// Interpolate a nodal field given at the mesh (geometry) nodes to all velocity nodes
    /// through the isoparametric map (`values` has `dim` components per mesh node; the
    /// result has `dim` per velocity node).
    pub fn extend_from_mesh_nodes(&self, mesh: &Mesh, values: &[f64], out: &mut [f64]) {
        let (d, ng, nv) = (self.dim, self.shape.num_nodes(), self.nodes_per_cell);
        out[..values.len()].copy_from_slice(values);
        let mut gv = vec![0.0; ng];
        let mut gg = vec![[0.0; 3]; ng];
        for c in 0..self.num_cells {
            let cn = mesh.cell_nodes(c);
            for local in ng..nv {
                self.geometry
                    .eval(self.element.nodes[local], &mut gv, &mut gg);
                let id = self.cell_vnodes[c * nv + local];
                for k in 0..d {
                    out[id * d + k] = (0..ng).map(|i| gv[i] * values[cn[i] * d + k]).sum();
                }
            }
        }
    }
}
