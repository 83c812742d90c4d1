"""Shipped data per robot model (``sca_gym.models``): ``icub_v2_5/`` holds the derived
collision pairs and the symmetry report of iCubGazeboV2_5, and will hold the learned
boundary models with their model cards."""
