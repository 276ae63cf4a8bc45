"""``python -m train.ppo``: the checkout's entry point to :mod:`amr_gym.train.ppo`."""

from amr_gym.train.ppo import main

if __name__ == "__main__":
    raise SystemExit(main())
