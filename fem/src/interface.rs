//! Interfaces as spaces: the trace of a process's velocity (displacement) space on a
//! boundary region, and the transfer of interface quantities through it.
//!
//! An [`Interface`] holds the facets of a boundary region, the velocity-space nodes on
//! them (for P2+ tetrahedra the face-bubble nodes too), the facet quadrature with the
//! normals of the curved (isoparametric) facets, and its *exchange nodes*: the mesh
//! (geometry) nodes of the region. The exchange nodes are what two conforming meshes
//! share — a P2+ tetrahedral face and a Q2 face split into two triangles have the same
//! geometry nodes but not the same bubbles — so interface data travel at them:
//!
//! * **displacements and velocities** are nodal values at the exchange nodes; inside the
//!   process they are extended to the other velocity nodes by the isoparametric geometry
//!   basis, `v(x_b) = Σ_j N_j(ξ_b) v_j` ([`Interface::extend`]);
//! * **forces** are consistent nodal forces: a traction `s` on the region gives the
//!   velocity-node forces `f_i = ∫_Γ s φ_i dΓ` (the boundary term of eq. 9 or 23), and
//!   these are condensed onto the exchange nodes by the transpose of the extension,
//!   `F_j = f_j + Σ_b N_j(ξ_b) f_b` ([`Interface::condense`]). The pair is dual: the work
//!   `Σ_j F_j·v_j` of the condensed forces on any field of the geometry space equals
//!   `Σ_i f_i·v(x_i)`. Since `Σ_j N_j = 1` and the geometry space holds `x`, the total
//!   force `Σ_j F_j = ∫_Γ s dΓ` and the moment `Σ_j x_j × F_j = ∫_Γ x × s dΓ` are kept to
//!   round-off, bubbles included.
//!
//! A nodal force is not a traction: the wire kind `NodalForce` carries `F_j` (force units,
//! three per exchange node), the kind `Traction` a traction per unit area.

use crate::dofmap::DofMap;
use crate::fe::{default_degree, FacetValues};
use crate::mesh::{BoundaryFacet, Mesh};
use crate::Error;

/// The trace of the velocity space on a boundary region.
#[derive(Clone, Debug)]
pub struct Interface {
    pub region: String,
    pub facets: Vec<BoundaryFacet>,
    /// exchange nodes: the mesh (geometry) nodes of the region's facets, ascending; they
    /// are velocity nodes too (the first velocity nodes are the mesh nodes)
    pub nodes: Vec<usize>,
    /// every velocity node of the region's facets, ascending (face bubbles included)
    pub vnodes: Vec<usize>,
    /// velocity nodes that are not exchange nodes, with the geometry basis at them:
    /// `(velocity node, [(index into nodes, N_j)])`
    extension: Vec<(usize, Vec<(usize, f64)>)>,
    fv: FacetValues,
}

impl Interface {
    /// The interface of boundary region `region` (an error names the regions there are).
    pub fn new(mesh: &Mesh, dm: &DofMap, region: &str) -> Result<Interface, Error> {
        let facets = mesh
            .facets_of(region)
            .map_err(|e| e.context(format!("interface \"{region}\"")))?;
        let nodes = mesh.facets_node_ids(&facets);
        let vnodes = crate::assembly::facet_vnodes(dm, &facets);
        let ng = dm.geometry.len();
        let (mut gv, mut gg) = (vec![0.0; ng], vec![[0.0; 3]; ng]);
        let mut extension: Vec<(usize, Vec<(usize, f64)>)> = Vec::new();
        let mut seen = std::collections::HashSet::new();
        for f in &facets {
            let cn = mesh.cell_nodes(f.cell);
            let vn = dm.cell_vnodes(f.cell);
            for local in dm.element.facet_nodes(f.facet) {
                if local < ng || !seen.insert(vn[local]) {
                    continue;
                }
                dm.geometry.eval(dm.element.nodes[local], &mut gv, &mut gg);
                let weights = (0..ng)
                    .filter(|&j| gv[j].abs() > 1e-14)
                    .map(|j| {
                        let k = nodes.binary_search(&cn[j]).map_err(|_| {
                            Error::new(format!(
                                "interface \"{region}\": geometry node {} of the bubble at velocity node {} is not on the region",
                                cn[j], vn[local]
                            ))
                        })?;
                        Ok((k, gv[j]))
                    })
                    .collect::<Result<Vec<_>, Error>>()?;
                extension.push((vn[local], weights));
            }
        }
        Ok(Interface {
            region: region.to_string(),
            facets,
            nodes,
            vnodes,
            extension,
            fv: FacetValues::new(&dm.geometry, &dm.element, default_degree(mesh.shape)),
        })
    }

    /// Number of exchange nodes.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// Coordinates of the exchange nodes, `x y z` per node.
    pub fn coordinates(&self, mesh: &Mesh) -> Vec<f64> {
        self.nodes.iter().flat_map(|&n| mesh.nodes[n]).collect()
    }

    /// Condense velocity-node forces (`force(v)` for each velocity node `v` of the
    /// region) onto the exchange nodes: `F_j = f_j + Σ_b N_j(ξ_b) f_b`.
    pub fn condense(&self, force: impl Fn(usize) -> [f64; 3]) -> Vec<[f64; 3]> {
        let mut out: Vec<[f64; 3]> = self.nodes.iter().map(|&n| force(n)).collect();
        for (v, weights) in &self.extension {
            let f = force(*v);
            for &(k, w) in weights {
                for a in 0..3 {
                    out[k][a] += w * f[a];
                }
            }
        }
        out
    }

    /// The forces a residual vector `r` (node-blocked, `dm.dim` per velocity node) holds
    /// on the region, `−r`, condensed onto the exchange nodes (3D vectors).
    pub fn forces_from_residual(&self, dm: &DofMap, r: &[f64]) -> Vec<[f64; 3]> {
        let d = dm.dim;
        self.condense(|v| [0, 1, 2].map(|c| if c < d { -r[v * d + c] } else { 0.0 }))
    }

    /// Extend values at the exchange nodes to every velocity node of the region:
    /// `(velocity node, value)`, the exchange nodes first.
    pub fn extend(&self, values: &[[f64; 3]]) -> Vec<(usize, [f64; 3])> {
        let mut out: Vec<(usize, [f64; 3])> = self
            .nodes
            .iter()
            .copied()
            .zip(values.iter().copied())
            .collect();
        for (v, weights) in &self.extension {
            let mut x = [0.0; 3];
            for &(k, w) in weights {
                for a in 0..3 {
                    x[a] += w * values[k][a];
                }
            }
            out.push((*v, x));
        }
        out
    }

    /// The consistent velocity-node forces `f_i = ∫_Γ s(x, n) φ_i dΓ` of a traction `s`
    /// given as a function of the position and the unit outward normal, condensed onto
    /// the exchange nodes.
    pub fn traction_forces(
        &mut self,
        mesh: &Mesh,
        dm: &DofMap,
        s: impl Fn([f64; 3], [f64; 3]) -> [f64; 3],
    ) -> Result<Vec<[f64; 3]>, Error> {
        let mut f = vec![[0.0; 3]; dm.num_vnodes()];
        for bf in &self.facets {
            self.fv.reinit(mesh, bf.cell, bf.facet)?;
            let vn = dm.cell_vnodes(bf.cell);
            for q in 0..self.fv.nq() {
                let sq = s(self.fv.x[q], self.fv.normals[q]);
                for local in dm.element.facet_nodes(bf.facet) {
                    let w = self.fv.phi(q, local) * self.fv.jxw[q];
                    for a in 0..3 {
                        f[vn[local]][a] += w * sq[a];
                    }
                }
            }
        }
        Ok(self.condense(|v| f[v]))
    }

    /// `∫_Γ g(x, n) dΓ` by the facet quadrature.
    pub fn integrate(
        &mut self,
        mesh: &Mesh,
        g: impl Fn([f64; 3], [f64; 3]) -> [f64; 3],
    ) -> Result<[f64; 3], Error> {
        let mut total = [0.0; 3];
        for bf in &self.facets {
            self.fv.reinit(mesh, bf.cell, bf.facet)?;
            for q in 0..self.fv.nq() {
                let v = g(self.fv.x[q], self.fv.normals[q]);
                for a in 0..3 {
                    total[a] += self.fv.jxw[q] * v[a];
                }
            }
        }
        Ok(total)
    }
}

/// Sum of 3D vectors.
pub fn total(forces: &[[f64; 3]]) -> [f64; 3] {
    forces
        .iter()
        .fold([0.0; 3], |t, f| [t[0] + f[0], t[1] + f[1], t[2] + f[2]])
}
