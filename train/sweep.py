"""``python -m train.sweep``: the checkout's entry point to :mod:`amr_gym.train.sweep`."""

from amr_gym.train.sweep import main

if __name__ == "__main__":
    raise SystemExit(main())
