"""Shipped data per robot model (``sca_gym.models``): ``icub_v2_5/`` holds the derived
collision pairs, pair bounds and symmetry report of iCubGazeboV2_5, the learned
boundary models with their model cards (``nn-1cm/``, ``nn-3cm/``), their held-out test
sets (``testsets/``), the recipe that rebuilds them (``recipe.json``) and the planning
queries."""
