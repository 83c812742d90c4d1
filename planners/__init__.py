"""OMPL plugin of sca-gym (``sca_gym.planners``).

Validity checking, gradient-guided sampling and motion validation with the learned
boundary functions are built on the fast evaluator; nothing is exported yet.
"""
