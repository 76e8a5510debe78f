"""Planning the flick: the NLP over force, point and direction for the perfect flip with the least pitch.

``variables``  `PLAN`: the plan vector's decision variables by name, their scales
``problem``    `PlanProblem`: decision variables, bounds, the planning grid, one flight
``functions``  the CasADi functions of a problem structure (flight, batch summary, sensitivities,
               the NLP and its solvers), compiled and cached
``nlp``        `PlanNLP`: one local solve (active-set SQP, IPOPT as fallback or by choice)
``screening``  batched evaluation of many plans, the multi-start screen
``solve``      `solve_plan`: screen, local solves, the best plan and its report
``robust``     Monte Carlo under execution noise, and optimising for it
``sweep``      one factor at a time (the seed paper's Figures 15-17)
"""
