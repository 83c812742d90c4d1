"""PPO on an sca-gym reaching env: ``examples/train.py --algo ppo`` under its old name.

    python examples/train_ppo.py --env sca_gym/ICubReachSafe-v0 --timesteps 200000 \\
        --out runs/ppo_safe

Takes every option of ``examples/train.py`` (progress bar, periodic evaluation with
success rate, return and cost, CSV logs, ``--n-envs``, ``--seed``).
"""

from __future__ import annotations

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from train import main  # noqa: E402

if __name__ == "__main__":
    main(["--algo", "ppo", *sys.argv[1:]])
