"""problems — one module per formulation (GMPC, Euler NMPC, Lie-group NMPC).

Each module writes its stage dynamics and costs once, as CasADi SX expressions of
(state, input, stage parameters), and registers itself by name; backends generate
solver problems from those expressions.
"""
