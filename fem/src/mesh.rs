//! Meshes of one cell shape with quadratic (isoparametric) geometry, named boundary regions
//! (tagged cell facets) and named cell regions (for example the layers of an arterial wall).

use crate::element::CellShape;
use crate::Error;
use std::collections::HashMap;

/// A named tag.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Region {
    pub tag: u32,
    pub name: String,
}

/// A boundary facet: local facet `facet` of cell `cell`, carrying a boundary-region tag.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BoundaryFacet {
    pub cell: usize,
    pub facet: usize,
    pub tag: u32,
}

/// The boundary region name that means the whole exterior boundary (scenes:
/// `regions = ["all"]`).
pub const ALL: &str = "all";

/// Unstructured mesh of one quadratic cell shape.
#[derive(Clone, Debug)]
pub struct Mesh {
    pub shape: CellShape,
    /// Node coordinates (z = 0 in 2D).
    pub nodes: Vec<[f64; 3]>,
    /// Cell connectivity, `shape.num_nodes()` node indices per cell, VTK node order.
    pub cells: Vec<usize>,
    /// Cell-region tag of each cell.
    pub cell_tags: Vec<u32>,
    pub cell_regions: Vec<Region>,
    pub boundary: Vec<BoundaryFacet>,
    pub boundary_regions: Vec<Region>,
}

impl Mesh {
    pub fn dim(&self) -> usize {
        self.shape.dim()
    }

    pub fn num_cells(&self) -> usize {
        self.cells.len() / self.shape.num_nodes()
    }

    pub fn cell_nodes(&self, c: usize) -> &[usize] {
        let n = self.shape.num_nodes();
        &self.cells[c * n..(c + 1) * n]
    }

    /// Global node indices of a boundary facet, in the facet's node order.
    pub fn facet_node_ids(&self, f: &BoundaryFacet) -> Vec<usize> {
        let cn = self.cell_nodes(f.cell);
        self.shape.facet_nodes()[f.facet]
            .iter()
            .map(|&i| cn[i])
            .collect()
    }

    /// The mesh nodes of `facets`, sorted, each once.
    pub fn facets_node_ids(&self, facets: &[BoundaryFacet]) -> Vec<usize> {
        let mut nodes: Vec<usize> = facets.iter().flat_map(|f| self.facet_node_ids(f)).collect();
        nodes.sort_unstable();
        nodes.dedup();
        nodes
    }

    /// Tag of the boundary region called `name`; the error lists the names there are.
    pub fn boundary_tag(&self, name: &str) -> Result<u32, Error> {
        find_region(&self.boundary_regions, name, "boundary region")
    }

    /// Tag of the cell region called `name`.
    pub fn cell_tag(&self, name: &str) -> Result<u32, Error> {
        find_region(&self.cell_regions, name, "cell region")
    }

    /// Boundary facets of the region called `name`; [`ALL`] names the whole exterior
    /// boundary ([`exterior_boundary`](Self::exterior_boundary)).
    pub fn facets_of(&self, name: &str) -> Result<Vec<BoundaryFacet>, Error> {
        if name == ALL {
            return Ok(self.exterior_boundary());
        }
        let tag = self.boundary_tag(name)?;
        Ok(self
            .boundary
            .iter()
            .copied()
            .filter(|f| f.tag == tag)
            .collect())
    }

    /// Facets that belong to exactly one cell (the domain boundary), as (cell, facet).
    pub fn exterior_facets(&self) -> Vec<(usize, usize)> {
        let mut count: HashMap<Vec<usize>, (usize, usize, usize)> = HashMap::new();
        for c in 0..self.num_cells() {
            let cn = self.cell_nodes(c);
            for (f, fv) in self.shape.facet_vertices().iter().enumerate() {
                let mut key: Vec<usize> = fv.iter().map(|&i| cn[i]).collect();
                key.sort_unstable();
                count
                    .entry(key)
                    .and_modify(|e| e.2 += 1)
                    .or_insert((c, f, 1));
            }
        }
        let mut out: Vec<_> = count
            .into_values()
            .filter(|e| e.2 == 1)
            .map(|e| (e.0, e.1))
            .collect();
        out.sort_unstable();
        out
    }

    /// The exterior facets as boundary facets (tag 0): the whole boundary.
    pub fn exterior_boundary(&self) -> Vec<BoundaryFacet> {
        self.exterior_facets()
            .into_iter()
            .map(|(cell, facet)| BoundaryFacet {
                cell,
                facet,
                tag: 0,
            })
            .collect()
    }

    /// Attach boundary facets given by their vertex node ids (any order) and tag, as read
    /// from a file; each must be a facet of a cell.
    pub fn attach_boundary(&mut self, facets: &[(Vec<usize>, u32)]) -> Result<(), Error> {
        let mut lookup: HashMap<Vec<usize>, (usize, usize)> = HashMap::new();
        for c in 0..self.num_cells() {
            let cn = self.cell_nodes(c);
            for (f, fv) in self.shape.facet_vertices().iter().enumerate() {
                let mut key: Vec<usize> = fv.iter().map(|&i| cn[i]).collect();
                key.sort_unstable();
                lookup.insert(key, (c, f));
            }
        }
        for (k, (verts, tag)) in facets.iter().enumerate() {
            let mut key = verts.clone();
            key.sort_unstable();
            let &(cell, facet) = lookup.get(&key).ok_or_else(|| {
                Error::new(format!(
                    "boundary element {k} (tag {tag}, vertices {verts:?}) is not a facet of any cell"
                ))
            })?;
            self.boundary.push(BoundaryFacet {
                cell,
                facet,
                tag: *tag,
            });
        }
        Ok(())
    }

    /// Check connectivity, tags and names; returns the first problem found.
    pub fn validate(&self) -> Result<(), Error> {
        let nn = self.shape.num_nodes();
        if !self.cells.len().is_multiple_of(nn) {
            return Err(Error::new(format!(
                "connectivity length {} is not a multiple of {nn} nodes per {} cell",
                self.cells.len(),
                self.shape.name()
            )));
        }
        if self.num_cells() == 0 {
            return Err(Error::new("mesh has no cells"));
        }
        if let Some((c, &n)) = self
            .cells
            .iter()
            .enumerate()
            .find(|(_, &n)| n >= self.nodes.len())
        {
            return Err(Error::new(format!(
                "cell {} refers to node {n}, but there are {} nodes",
                c / nn,
                self.nodes.len()
            )));
        }
        if let Some((i, p)) = self
            .nodes
            .iter()
            .enumerate()
            .find(|(_, p)| p.iter().any(|v| !v.is_finite()))
        {
            return Err(Error::new(format!(
                "node {i} has a non-finite coordinate {p:?}"
            )));
        }
        if self.cell_tags.len() != self.num_cells() {
            return Err(Error::new(format!(
                "{} cell tags for {} cells",
                self.cell_tags.len(),
                self.num_cells()
            )));
        }
        for (what, regions) in [
            ("cell", &self.cell_regions),
            ("boundary", &self.boundary_regions),
        ] {
            for (i, r) in regions.iter().enumerate() {
                if regions[..i]
                    .iter()
                    .any(|o| o.tag == r.tag || o.name == r.name)
                {
                    return Err(Error::new(format!(
                        "{what} region '{}' (tag {}) is defined twice",
                        r.name, r.tag
                    )));
                }
            }
        }
        for f in &self.boundary {
            if f.cell >= self.num_cells() || f.facet >= self.shape.num_facets() {
                return Err(Error::new(format!("boundary facet {f:?} is out of range")));
            }
        }
        Ok(())
    }

    /// The mesh size `h`: the largest cell diameter (the largest distance between two
    /// vertices of a cell). The one definition of `h` in every study.
    pub fn diameter(&self) -> f64 {
        (0..self.num_cells()).fold(0.0, |h, c| h.max(self.edge_range(c)[1]))
    }

    /// The shortest distance between two vertices of a cell, over the mesh: how thin the
    /// thinnest cell is (0.0625 for the Womersley channel's 0.5 × 0.0625 cells).
    pub fn shortest_edge(&self) -> f64 {
        (0..self.num_cells()).fold(f64::INFINITY, |h, c| h.min(self.edge_range(c)[0]))
    }

    /// The shortest and the longest distance between two vertices of cell `c`.
    pub fn edge_range(&self, c: usize) -> [f64; 2] {
        let v = &self.cell_nodes(c)[..self.shape.num_vertices()];
        let mut range = [f64::INFINITY, 0.0f64];
        for (i, &a) in v.iter().enumerate() {
            for &b in &v[i + 1..] {
                let (p, q) = (self.nodes[a], self.nodes[b]);
                let d =
                    ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
                range = [range[0].min(d), range[1].max(d)];
            }
        }
        range
    }

    /// Bounding box (min, max).
    pub fn bounding_box(&self) -> ([f64; 3], [f64; 3]) {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for p in &self.nodes {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        (lo, hi)
    }
}

fn find_region(regions: &[Region], name: &str, what: &str) -> Result<u32, Error> {
    regions
        .iter()
        .find(|r| r.name == name)
        .map(|r| r.tag)
        .ok_or_else(|| {
            let names: Vec<_> = regions.iter().map(|r| r.name.as_str()).collect();
            Error::new(format!(
                "no {what} named '{name}'; the mesh has: {}",
                if names.is_empty() {
                    "none".to_string()
                } else {
                    names.join(", ")
                }
            ))
        })
}
