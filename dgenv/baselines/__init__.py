"""Optimisation baselines: particle swarm optimisation (dissertation section 3.4, Appendix D).

``pso.pso`` minimises a vectorised objective ``f(X) -> J`` (one call scores the whole swarm);
``test_functions`` holds the four 2-D test functions of Tables 3.1-3.4. See docs/pso.md.
"""
