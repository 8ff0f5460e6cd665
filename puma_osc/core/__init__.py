"""What a running node needs, pure: the PUMA 560, its model, the operational space, goals,
obstacles and distances, the command authority's decision, parameter tables, errors, stamps.

May import: the standard library, numpy, Pinocchio (eigenpy); nothing else of the package
(test/test_purity.py, test/test_layering.py).
"""
