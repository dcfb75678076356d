"""The whole flexible plate as a Kirchhoff plate, by finite elements (docs/design.md, "The plate
as a plate").

Kirchhoff's equation for the deflection w(x, z, t) [m] of a plate of flexural rigidity
D = E h^3 / (12 (1 - nu^2)) [N m] and areal mass rho h [kg/m^2],

    D (w_xxxx + 2 w_xxzz + w_zzzz) + rho h w_tt = 0,

in its weak form: the bending energy a(w, v) = D int [(1 - nu) w_,ij v_,ij + nu lap w lap v] dA
and the mass m(w, v) = rho h int w v dA; free edges are its natural boundary conditions.
Discretised by the Argyris triangle (scikit-fem `ElementTriArgyris`): quintic and C1, so the
discrete space is conforming and its eigenvalues are Rayleigh-Ritz upper bounds, converging
from above (Leissa's square cantilever, tests/test_platefem.py).

The drive rod holds the plate over the disc x^2 + z^2 <= rod_radius^2 at its centre: there w
is the rod's motion and the slopes vanish (a rigid rod, glued). On the mesh every node in the
disc has all its degrees of freedom held, and every edge in it its normal slope; the mesh has
nodes at x, z = 0 and +-rod_radius, so the held set fills the disc as the mesh is refined.
A unit rod motion is then w = 1 (the rigid translation, `PlateFE.rigid`) plus a deflection
that vanishes on the disc: the span of the held plate's modes (`forced_response`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse.linalg import eigsh
from skfem import Basis, BilinearForm, ElementTriArgyris, MeshQuad, MeshTri
from skfem.helpers import dd, ddot, trace

from pipeline.scene import Plate

Array = NDArray[np.float64]
GRADING = 1.5  # node spacing grows as s^GRADING from the rod to the edge: finest at the rod
INTORDER = 10  # quadrature exact for the quintic mass integrand on straight triangles


@dataclass(frozen=True)
class Sheet:
    """The plate's material and thickness."""

    thickness: float  # h [m]
    youngs_modulus: float  # E [Pa]
    poisson_ratio: float  # nu [-]
    density: float  # rho [kg/m^3]

    @classmethod
    def of(cls, plate: Plate) -> Sheet:
        return cls(plate.thickness, plate.youngs_modulus, plate.poisson_ratio, plate.density)

    @property
    def rigidity(self) -> float:
        """D = E h^3 / (12 (1 - nu^2)) [N m]."""
        return self.youngs_modulus * self.thickness**3 / (12.0 * (1.0 - self.poisson_ratio**2))

    @property
    def areal_mass(self) -> float:
        """rho h [kg/m^2]."""
        return self.density * self.thickness


@dataclass(frozen=True)
class PlateFE:
    """The assembled plate: stiffness and mass over every degree of freedom, and the free ones."""

    basis: Basis
    stiffness: sp.csr_matrix  # [N m] per unit dof
    mass: sp.csr_matrix  # [kg]
    free: NDArray[np.int64]  # the dofs not held (by the rod or a clamped edge)

    @property
    def rigid(self) -> Array:
        """The rigid translation w = 1: every nodal value 1, every derivative 0."""
        r = np.zeros(self.basis.N)
        r[self.basis.nodal_dofs[0]] = 1.0
        return r

    def values(self, vectors: Array, x: Array, z: Array) -> Array:
        """w at the points (x, z) [m] of each column of `vectors`: shape (columns, *x.shape)."""
        x, z = np.broadcast_arrays(np.asarray(x, float), np.asarray(z, float))
        probes = self.basis.probes(np.vstack([x.ravel(), z.ravel()]))
        return (probes @ np.atleast_2d(vectors.T).T).T.reshape(-1, *x.shape)

    def nodal_values(self, vector: Array) -> Array:
        """w at the mesh's nodes [m]: the largest |w| of a shape is among them or near."""
        return vector[self.basis.nodal_dofs[0]]

    def arrays(self) -> dict[str, Array]:
        """The assembled plate as arrays (`from_arrays`): its matrices' CSR parts, the free
        dofs."""
        out = {"free": self.free}
        for name in ("stiffness", "mass"):
            matrix = getattr(self, name)
            for part in ("data", "indices", "indptr"):
                out[f"{name}_{part}"] = getattr(matrix, part)
        return out

    @classmethod
    def from_arrays(cls, mesh: MeshTri, arrays: dict[str, Array]) -> PlateFE:
        """The plate `arrays` holds, on its `mesh`, with a basis that reads values at points
        (`values`) and assembles nothing: the quadrature of assembly, INTORDER, is most of
        the cost of building a basis (1.3 s of 1.4 s on the default mesh, measured)."""
        basis = Basis(mesh, ElementTriArgyris(), intorder=1)
        size = (basis.N, basis.N)
        matrices = [
            sp.csr_matrix(
                tuple(arrays[f"{name}_{part}"] for part in ("data", "indices", "indptr")), size
            )
            for name in ("stiffness", "mass")
        ]
        return cls(basis, *matrices, np.asarray(arrays["free"]))


@BilinearForm
def _bending(u, v, w):
    return (1.0 - w.nu) * ddot(dd(u), dd(v)) + w.nu * trace(dd(u)) * trace(dd(v))


@BilinearForm
def _mass(u, v, w):
    return u * v


def assemble(sheet: Sheet, held: NDArray[np.int64], basis: Basis) -> PlateFE:
    """The plate of `sheet` on `basis`, its dofs `held` fixed."""
    stiffness = sheet.rigidity * _bending.assemble(basis, nu=sheet.poisson_ratio)
    mass = sheet.areal_mass * _mass.assemble(basis)
    return PlateFE(basis, stiffness.tocsr(), mass.tocsr(), basis.complement_dofs(held))


def _axis(half: float, rod: float, cells: int) -> Array:
    """Node positions on [-half, half]: 0, +-rod, and `cells` cells from the rod to each end,
    graded as s^GRADING (nested: doubling `cells` keeps every node)."""
    inner = np.linspace(0.0, rod, max(1, cells // 6) + 1)
    outer = rod + (half - rod) * np.linspace(0.0, 1.0, cells + 1)[1:] ** GRADING
    side = np.concatenate([inner, outer])
    return np.concatenate([-side[::-1], side[1:]])


def rod_mesh(plate: Plate, *, cells: int) -> MeshTri:
    """The whole plate (2W x span) in crisscrossed rectangles, `cells` along W: the mesh is
    its own mirror image in x and in z, so are the modes."""
    W, b, r = plate.half_width, 0.5 * plate.span, plate.rod_radius
    across = max(2, round(cells * b / W))
    return MeshQuad.init_tensor(_axis(W, r, cells), _axis(b, r, across)).to_meshtri(style="x")


def rod_held(plate: Plate, *, cells: int) -> PlateFE:
    """The whole plate held over the rod's disc at its centre (module docstring)."""
    mesh = rod_mesh(plate, cells=cells)
    basis = Basis(mesh, ElementTriArgyris(), intorder=INTORDER)
    inside = plate.rod_radius * (1.0 + 1e-9)
    nodes = np.nonzero(np.hypot(*mesh.p) <= inside)[0]
    facets = np.nonzero(np.all(np.hypot(*mesh.p[:, mesh.facets]) <= inside, axis=0))[0]
    held = np.concatenate([basis.get_dofs(nodes=nodes).all(), basis.get_dofs(facets=facets).all()])
    return assemble(Sheet.of(plate), held, basis)


@dataclass(frozen=True)
class Modes:
    """Natural modes of a held plate, ascending: frequencies [Hz] and M-orthonormal shapes
    (columns over every dof, zero on the held ones)."""

    frequency_hz: Array
    vectors: Array
    symmetry: tuple[str, ...]  # per mode, x then z: "S" symmetric, "A" antisymmetric, "" none

    def select(self, keep: NDArray[np.bool_]) -> Modes:
        sym = tuple(s for s, k in zip(self.symmetry, keep, strict=True) if k)
        return Modes(self.frequency_hz[keep], self.vectors[:, keep], sym)


def modes(fe: PlateFE, count: int, *, half: tuple[float, float] | None = None) -> Modes:
    """The `count` lowest natural modes (shift-invert Lanczos about 0). With the plate's half
    sizes `half` = (W, b) [m] each mode's symmetry about x = 0 and z = 0 is classified."""
    k, m = fe.stiffness[fe.free][:, fe.free], fe.mass[fe.free][:, fe.free]
    lam, vec = eigsh(k.tocsc(), k=count, M=m.tocsc(), sigma=0.0, which="LM")
    order = np.argsort(lam)
    vectors = np.zeros((fe.basis.N, count))
    vectors[fe.free] = vec[:, order]
    frequency = np.sqrt(np.maximum(lam[order], 0.0)) / (2.0 * math.pi)
    symmetry = ("",) * count if half is None else _symmetries(fe, vectors, half)
    return Modes(frequency, vectors, symmetry)


def _symmetries(fe: PlateFE, vectors: Array, half: tuple[float, float]) -> tuple[str, ...]:
    """ "S" or "A" about x = 0, then about z = 0, of each shape: the sign of its correlation
    with its mirror image on points spread over a quarter of the plate."""
    rng = np.random.default_rng(0)
    x, z = (rng.uniform(0.2, 0.95, 16) * h for h in half)
    w = fe.values(vectors, x, z)
    signs = [
        np.sum(fe.values(vectors, sx * x, sz * z) * w, axis=1) for sx, sz in ((-1, 1), (1, -1))
    ]
    return tuple("".join("S" if s[i] > 0 else "A" for s in signs) for i in range(w.shape[0]))


def wet_modes(modes: Modes, added: Array) -> tuple[Array, Array]:
    """Frequencies [Hz] and shapes (dof columns) of the held plate in water: in the basis of
    its dry modes, diag(omega_k^2) x = omega^2 (I + M_a) x, M_a the modes' generalized added
    mass [kg] (`added` without its first row and column, the rigid translation's: the rod
    holds the plate still for a natural mode)."""
    lam = (2.0 * math.pi * modes.frequency_hz) ** 2
    n = lam.size
    mu, x = scipy.linalg.eigh(np.diag(lam), np.eye(n) + added[1:, 1:])
    return np.sqrt(mu) / (2.0 * math.pi), modes.vectors @ x


def forced_response(fe: PlateFE, modes: Modes, frequency: float, added: Array) -> Array:
    """The steady shape (dofs) of a unit rod motion sin(omega t), in phase.

    w = r + sum_k q_k phi_k (r the rigid translation, phi_k the held plate's M-orthonormal
    modes); Galerkin on the phi_i, with K r = 0 and the added mass M_a over (r, phi_1, ...):

        (omega_k^2 delta_ik - omega^2 (delta_ik + M_a,ik)) q_k = omega^2 (phi_i^T M r + M_a,i0).
    """
    omega2 = (2.0 * math.pi * frequency) ** 2
    lam = (2.0 * math.pi * modes.frequency_hz) ** 2
    n = lam.size
    lhs = np.diag(lam) - omega2 * (np.eye(n) + added[1:, 1:])
    rhs = omega2 * (modes.vectors.T @ (fe.mass @ fe.rigid) + added[1:, 0])
    return fe.rigid + modes.vectors @ np.linalg.solve(lhs, rhs)


def sign_changes(s: Array, w: Array) -> list[float]:
    """Positions s where w changes sign, by linear interpolation. Values within round-off of
    zero (1e-12 of the largest |w|: a held disc) are skipped, not counted as a change."""
    s, w = np.asarray(s, float), np.asarray(w, float)
    keep = np.abs(w) > 1e-12 * np.max(np.abs(w))
    s, w = s[keep], w[keep]
    flips = np.nonzero(np.sign(w[1:]) != np.sign(w[:-1]))[0]
    return [float(s[i] - w[i] * (s[i + 1] - s[i]) / (w[i + 1] - w[i])) for i in flips]


def nodal_lines(fe: PlateFE, vectors: Array, plate: Plate, *, samples: int = 201) -> list[dict]:
    """Per column of `vectors`, where its nodal lines cross the quarter plate's four sides
    [m]: the centreline z = 0 and the side edge z = b (x from the rod), the axis x = 0 and
    the end x = W (z from the rod)."""
    W, b, r = plate.half_width, 0.5 * plate.span, plate.rod_radius
    s_x, s_z = np.linspace(r, W, samples), np.linspace(r, b, samples)
    zero, one = np.zeros(samples), np.ones(samples)
    sides = {  # name: (positions along it, x, z)
        "centreline_x_m": (s_x, s_x, zero),
        "side_edge_x_m": (s_x, s_x, b * one),
        "axis_z_m": (s_z, zero, s_z),
        "end_edge_z_m": (s_z, W * one, s_z),
    }
    x = np.concatenate([side[1] for side in sides.values()])
    z = np.concatenate([side[2] for side in sides.values()])
    w = fe.values(vectors, x, z).reshape(-1, len(sides), samples)
    return [
        {name: sign_changes(side[0], w_k[i]) for i, (name, side) in enumerate(sides.items())}
        for w_k in w
    ]
