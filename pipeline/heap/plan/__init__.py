"""The heap in plan view: h~(x~, z~, t~) over the quarter domain of a 3D bed pressure.

field.py    the plan bed field protocol; `Extruded`, a slice's field taken across
model.py    the balance laws (derivation), registry PLAN_MODELS: paper-linear, paper, exner
schemes.py  dimension-by-dimension finite volumes, registry PLAN_SCHEMES: upwind, muscl, weno5
solve.py    the stepper and `evolve_plan` on the slice's time loop and stop rules
"""

from pipeline.heap.plan.field import Extruded, PlanBedField
from pipeline.heap.plan.model import PLAN_MODELS, PlanBalance, make_plan_model
from pipeline.heap.plan.schemes import PLAN_SCHEMES, PlanGrid, PlanScheme, get_plan_scheme
from pipeline.heap.plan.solve import PlanEvolution, evolve_plan, steepest_gradient

__all__ = [
    "PLAN_MODELS",
    "PLAN_SCHEMES",
    "Extruded",
    "PlanBalance",
    "PlanBedField",
    "PlanEvolution",
    "PlanGrid",
    "PlanScheme",
    "evolve_plan",
    "get_plan_scheme",
    "make_plan_model",
    "steepest_gradient",
]
