#!/usr/bin/env bash
# Make the meshes of the paper's test cases, each as Gmsh MSH 4.1 and as VTU for ParaView.
#   bash runs/make-meshes.sh [OUTDIR]      (default: out/meshes)
set -euo pipefail
out=${1:-out/meshes}
cd "$(dirname "$0")/.."
cargo build --release -q -p mesher
m=target/release/mesher
for ext in msh vtu; do
  # Beltrami cube [-1,1]^3 (section 4.1.1, Figure 8): 4 cells per edge, hexahedra and 6 tetrahedra per cell
  $m box --dim 3 --cells 4 --shape hex --min -1 --max 1 --out "$out/beltrami-hex-4.$ext"
  $m box --dim 3 --cells 4 --shape tet --min -1 --max 1 --out "$out/beltrami-tet-4.$ext"
  # less appropriate hexahedra, vertical edges leaning by 20 degrees (Figure 11)
  $m skewed --dim 3 --cells 4 --shape hex --min -1 --max 1 --angle 20 --out "$out/beltrami-skewed-hex-4.$ext"
  # cantilever 10 x 1 x 1 for pure bending (section 4.2.2)
  $m beam --shape hex --cells-length 10 --cells-cross 1 --out "$out/beam-hex-10x1.$ext"
  $m beam --shape tet --cells-length 10 --cells-cross 2 --out "$out/beam-tet-10x2.$ext"
  # quarter thick-walled tube (Figure 17) and a two-layer carotid wall (media, adventitia)
  $m tube --shape hex --inner-radius 1 --outer-radius 2 --cells-radial 4 --cells-circ 8 --out "$out/tube-hex.$ext"
  $m tube --shape tet --inner-radius 0.71 --layer media:0.26 --layer adventitia:0.13 \
    --cells-radial 6 --cells-circ 8 --length 0.5 --out "$out/carotid-tet.$ext"
done
echo "meshes in $out (open the .vtu files in ParaView; colour by 'region')"
