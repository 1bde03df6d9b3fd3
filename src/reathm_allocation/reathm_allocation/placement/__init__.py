"""Actuator placement for ReaTHM testing with a CDPR: J-2 Procedure 1 as a tool.

spec (problem specification, J-2 Procedure 1 step 1), feasibility (Definition 1, Proposition 1,
the wrench-feasible workspace), collision (Algorithm 1), performance (c_p of eq. (8), the global
measure of eq. (7)), search (Procedure 1 step 2 over the placement parameter), plots (J-2
Figs. 11-14) and cli (``reathm-placement SPEC.yaml --out RESULT.json``).
"""
