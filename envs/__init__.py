"""Gymnasium environments of sca-gym (``sca_gym.envs``).

The PyBullet iCub reaching environments and the learned safety filter are built on the
boundary functions of the learning issue; none is registered yet.
"""
