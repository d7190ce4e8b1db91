"""From a Problem and a Method to a CasADi NLP on an hp mesh of LGL elements, and back.

Unknowns (scaled to O(1) per name): node states X and controls U (segment ends shared,
so states and controls are continuous), the models' algebraic unknowns Z (HeLion's
induced velocities), the final time t_f, and, when |V|, a or J are bounded, the lifted
kinematics: speed s >= 0 and a at every node, J at every element node (an element's
end nodes carry their own J, so jerk may jump between elements, as a bang-bang jerk
does). Element k spans the fraction ``frac_k`` of [0, t_f]; with tau in [-1, 1] its
time is t = t_f (c_k + (tau + 1) frac_k / 2).

Dynamics, multiplied through by t_f / 2 rather than divided (reference/planner-notes.md):

* ``galerkin``: the continuous Galerkin form of the seed, eq. (2), assembled over the
  elements: test functions are the continuous piecewise Lagrange basis, so on element
  k the rows are sum_j w_i d_ij x_j = w_i (frac_k t_f / 2) f(x_i, u_i), and at a node
  shared by two elements the two rows are added (the hat-shaped test function spans
  both). By LGL quadrature (exact to degree 2N - 1) the seed's
  D_ij = sum_k phi_i(t_k) phi_j'(t_k) w_k equals w_i d_ij.
* ``collocation``: plain LGL collocation, sum_j d_ij x_j = (frac_k t_f / 2) f(x_i, u_i)
  at every node of every element, both rows kept at shared nodes.

On one element the two are the same equations row-scaled by w_i > 0 (same solutions,
different multipliers and tolerance weighting); on several elements Galerkin imposes
only the w-weighted sum of the two rows at a shared node, collocation both.

Kinematics, as the seed's eq. (4) with d: s_i^2 = V_i . V_i (s pinned to 0 at the
hover ends, where the square root is not differentiable: lifting it is what makes a
hover-to-hover problem solvable at all); on every element (frac_k t_f / 2) a = d s and
(frac_k t_f / 2) J = d a. Control rates likewise from d on each element.

Between nodes: every box bound, the control rates, |V| (from the state polynomials, not
only s), a, J (the lifted ones and the true d|V|/dt, d2|V|/dt2 of the velocity
polynomials) and obstacles are also imposed at check points, through the (linear)
interpolation matrices of the element: ``dense_points`` equally spaced in each node
interval, then the ``checks`` the bound exchange adds (planner/solve.py), each set's rows
after all others. Obstacles also get OBSTACLE_POINTS per interval. At the hover ends,
where |V| = 0, J is |V''|, bounded there.

The pieces: ``mesh`` (the hp mesh's matrices), ``guess`` (the initial guess, the element
split it suggests, the unknowns' scales and start), ``layout`` (where each unknown lives
in w and its scale: the symbols, ``encode`` and ``decode``), ``boxes`` (the unknowns'
boxes, the ends and waypoints pinned), ``rows`` (one builder per family of rows), and
``core`` (:class:`Transcription`, which puts the rows in their order).
"""

from planner.transcription.boxes import box_per_name
from planner.transcription.core import Transcription
from planner.transcription.guess import (
    Guess,
    guess_path,
    guess_profile,
    kinematic_guess,
    phase_fractions,
    variable_scales,
)
from planner.transcription.layout import Layout, NodeValues
from planner.transcription.mesh import MeshMatrices, interior_interpolation, mesh_matrices

__all__ = ["Guess", "Layout", "MeshMatrices", "NodeValues", "Transcription", "box_per_name",
           "guess_path", "guess_profile", "interior_interpolation", "kinematic_guess",
           "mesh_matrices", "phase_fractions", "variable_scales"]
