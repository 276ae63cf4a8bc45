"""``python -m train.seeds``: the checkout's entry point to :mod:`amr_gym.train.seeds`."""

from amr_gym.train.seeds import main

if __name__ == "__main__":
    raise SystemExit(main())
