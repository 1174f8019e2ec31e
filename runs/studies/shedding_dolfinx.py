#!/usr/bin/env python3
"""The peer side of runs/studies/shedding_peers.py: vortex shedding behind a cylinder
(Schäfer-Turek 2D-2, Re 100) with DOLFINx on the very cells of our scene
(runs/meshes/cylinder-shedding.msh, 4 090 quad9 cells, handed over as an .npz of nodes and
cells in Gmsh's node order).

Taylor-Hood Q2-Q1 on the quadratic (curved) cells, BDF2 (the first step backward Euler), the
convection semi-implicit: ((2 u^n - u^(n-1)) . grad) u^(n+1), one linear solve per step, the
matrix assembled and factored by MUMPS (PETSc preonly + LU) every step; the viscous term in the
symmetric-gradient form 2 nu (eps(u), eps(v)), so the outflow's natural condition is the same
zero traction as our scene's; a 3 x 3 Gauss rule (quadrature degree 5, ours on quadrilaterals).
Boundaries found geometrically: inflow x = 0 (parabola of peak 1.5), walls y = 0 and y = 0.41
and the cylinder (no slip), outflow x = 2.2 (zero traction).

The force of the fluid on the cylinder F = -int_S sigma n ds (n the fluid's outward normal),
C = 2 F / (rho U^2 D) with U = 1, D = 0.1, evaluated as the reaction (the step's residual
tested with e_i on the cylinder's velocity nodes, as our fluid's boundary force is), and as the
surface integral of the computed stress (cd_surface, cl_surface: less accurate on this mesh).

Run it with the system interpreter, one process, one thread:

    OMP_NUM_THREADS=1 /usr/bin/python3 runs/studies/shedding_dolfinx.py MESH.npz --dt 0.01 --t-end 6 --out forces.csv

Writes one CSV row per step (t, cd, cl, cd_surface, cl_surface, wall_s: the wall time of the step: assembly,
factorisation and solve) and prints a JSON summary (dofs, setup_s, loop_s) on stdout.
"""
import os
for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")
import argparse
import json
import sys
import time

import numpy as np
import ufl
from mpi4py import MPI
from petsc4py import PETSc
from dolfinx import fem, mesh
from dolfinx.io import gmshio
from dolfinx.fem.petsc import apply_lifting, assemble_matrix, assemble_vector, set_bc

NU = 1e-3
H = 0.41
UM = 1.5
CX, CY, R = 0.2, 0.2, 0.05


def make_mesh(path):
    data = np.load(path)
    x, cells = data["points"][:, :2].copy(), data["cells"].astype(np.int64)
    if cells.shape[1] != 9:
        raise SystemExit(f"{path}: expected quad9 cells, got {cells.shape[1]} nodes per cell")
    perm = gmshio.cell_perm_array(mesh.CellType.quadrilateral, 9)
    domain = ufl.Mesh(ufl.VectorElement("Lagrange", ufl.quadrilateral, 2))
    return mesh.create_mesh(MPI.COMM_SELF, cells[:, perm], x, domain)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("mesh")
    ap.add_argument("--dt", type=float, default=0.01)
    ap.add_argument("--t-end", type=float, default=6.0)
    ap.add_argument("--out", required=True)
    a = ap.parse_args()

    msh = make_mesh(a.mesh)
    t0 = time.perf_counter()
    cname = msh.ufl_cell().cellname()
    W = fem.FunctionSpace(msh, ufl.MixedElement([ufl.VectorElement("Lagrange", cname, 2),
                                                 ufl.FiniteElement("Lagrange", cname, 1)]))
    V, _ = W.sub(0).collapse()
    fdim = msh.topology.dim - 1
    msh.topology.create_connectivity(fdim, msh.topology.dim)

    def facets(marker):
        return mesh.locate_entities_boundary(msh, fdim, marker)

    walls = np.concatenate([facets(lambda x: np.isclose(x[1], 0.0) | np.isclose(x[1], H)),
                            facets(lambda x: (x[0] - CX) ** 2 + (x[1] - CY) ** 2 < (1.01 * R) ** 2)])
    cyl = facets(lambda x: (x[0] - CX) ** 2 + (x[1] - CY) ** 2 < (1.01 * R) ** 2)
    inlet = facets(lambda x: np.isclose(x[0], 0.0))
    u_in, u_zero = fem.Function(V), fem.Function(V)
    u_in.interpolate(lambda x: np.vstack((4 * UM * x[1] * (H - x[1]) / H ** 2, 0 * x[0])))
    bcs = [fem.dirichletbc(u_in, fem.locate_dofs_topological((W.sub(0), V), fdim, inlet), W.sub(0)),
           fem.dirichletbc(u_zero, fem.locate_dofs_topological((W.sub(0), V), fdim, walls), W.sub(0))]
    tags = mesh.meshtags(msh, fdim, np.sort(cyl), np.full(len(cyl), 1, dtype=np.int32))

    dx = ufl.dx(domain=msh, metadata={"quadrature_degree": 5})
    ds = ufl.ds(domain=msh, subdomain_data=tags, metadata={"quadrature_degree": 5})
    U, Un, Unm1 = fem.Function(W), fem.Function(W), fem.Function(W)
    u_n, u_nm1 = ufl.split(Un)[0], ufl.split(Unm1)[0]
    u, p = ufl.TrialFunctions(W)
    v, q = ufl.TestFunctions(W)
    idt = fem.Constant(msh, PETSc.ScalarType(1.0 / a.dt))
    # BDF2 weights (3/2, -2, 1/2) and extrapolation 2 u^n - u^(n-1); step 1: (1, -1, 0), u^0
    c0, c1, c2 = (fem.Constant(msh, PETSc.ScalarType(c)) for c in (1.0, -1.0, 0.0))
    e1, e2 = fem.Constant(msh, PETSc.ScalarType(1.0)), fem.Constant(msh, PETSc.ScalarType(0.0))
    eps = ufl.sym
    nu = fem.Constant(msh, PETSc.ScalarType(NU))
    adv = e1 * u_n + e2 * u_nm1
    form_a = fem.form((idt * c0 * ufl.inner(u, v) + 2 * nu * ufl.inner(eps(ufl.grad(u)), eps(ufl.grad(v)))
                       + ufl.inner(ufl.dot(ufl.grad(u), adv), v) - p * ufl.div(v) - q * ufl.div(u)) * dx)
    form_L = fem.form(-idt * ufl.inner(c1 * u_n + c2 * u_nm1, v) * dx)
    uh, ph = ufl.split(U)
    n = ufl.FacetNormal(msh)
    sigma = -ph * ufl.Identity(2) + 2 * nu * eps(ufl.grad(uh))
    scale = 2.0 / (1.0 * 1.0 ** 2 * 0.1)
    surface = [fem.form(-scale * ufl.dot(sigma, n)[i] * ds(1)) for i in range(2)]
    # the reaction: the step's residual tested with v_d = e_i on the cylinder's velocity
    # nodes (zero elsewhere) is int_S sigma n . v_d, so F_i = -(the cell terms)(v_d)
    cyl_dofs = [fem.locate_dofs_topological(V.sub(i), fdim, cyl) for i in range(2)]
    v_d = [fem.Function(V) for _ in range(2)]
    for i in range(2):
        v_d[i].x.array[cyl_dofs[i]] = 1.0
    reaction = [fem.form(-scale * (idt * ufl.inner(c0 * uh + c1 * u_n + c2 * u_nm1, w)
                                   + ufl.inner(ufl.dot(ufl.grad(uh), adv), w)
                                   + 2 * nu * ufl.inner(eps(ufl.grad(uh)), eps(ufl.grad(w)))
                                   - ph * ufl.div(w)) * dx) for w in v_d]
    check_area = fem.assemble_scalar(fem.form(1.0 * dx))
    check_perimeter = fem.assemble_scalar(fem.form(1.0 * ds(1)))
    if abs(check_area - (2.2 * H - np.pi * R ** 2)) > 1e-6 or abs(check_perimeter - 2 * np.pi * R) > 1e-6:
        raise SystemExit(f"{a.mesh}: area {check_area} and cylinder perimeter {check_perimeter} are "
                         "not the benchmark's: the node order or the cylinder's facets are wrong")

    ksp = PETSc.KSP().create(MPI.COMM_SELF)
    ksp.setType("preonly")
    ksp.getPC().setType("lu")
    ksp.getPC().setFactorSolverType("mumps")
    A = assemble_matrix(form_a, bcs=bcs)
    A.assemble()
    setup_s = time.perf_counter() - t0

    steps = int(round(a.t_end / a.dt))
    rows = []
    t1 = time.perf_counter()
    for k in range(1, steps + 1):
        ts = time.perf_counter()
        if k == 2:
            c0.value, c1.value, c2.value = 1.5, -2.0, 0.5
            e1.value, e2.value = 2.0, -1.0
        A.zeroEntries()
        assemble_matrix(A, form_a, bcs=bcs)
        A.assemble()
        b = assemble_vector(form_L)
        apply_lifting(b, [form_a], bcs=[bcs])
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        set_bc(b, bcs)
        ksp.setOperators(A)
        ksp.solve(b, U.vector)
        U.x.scatter_forward()
        b.destroy()
        wall = time.perf_counter() - ts
        cd, cl = (fem.assemble_scalar(f) for f in reaction)
        cd_s, cl_s = (fem.assemble_scalar(f) for f in surface)
        Unm1.x.array[:] = Un.x.array
        Un.x.array[:] = U.x.array
        if not (np.isfinite(cd) and np.isfinite(cl)):
            raise SystemExit(f"step {k}: the force is not finite (C_D {cd}, C_L {cl})")
        rows.append((k * a.dt, cd, cl, cd_s, cl_s, wall))
        if k % 50 == 0:
            print(f"step {k}/{steps} t = {k * a.dt:.3f} C_D {cd:.4f} C_L {cl:.4f}", file=sys.stderr, flush=True)
    loop_s = time.perf_counter() - t1
    with open(a.out, "w") as f:
        f.write("t,cd,cl,cd_surface,cl_surface,wall_s\n")
        for r in rows:
            f.write(",".join(f"{v:.10g}" for v in r) + "\n")
    print(json.dumps({"package": "DOLFINx", "element": "Q2-Q1 Taylor-Hood", "dofs": W.dofmap.index_map.size_global * W.dofmap.index_map_bs,
                      "cells": msh.topology.index_map(2).size_local, "setup_s": setup_s, "loop_s": loop_s,
                      "steps": steps, "dt": a.dt}))


if __name__ == "__main__":
    main()
